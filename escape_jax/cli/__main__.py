"""`python -m escape_jax.cli`: the `escape-jax` command."""

import sys

from . import main


sys.exit(main())
