"""The coefficient store: where the correction coefficients come from, for both families.

Each family (`Corrections` at constant acceleration, `KappaCorrections` for a finite
exhaust velocity) has a shipped file in the package (escape_jax/corrections.json and
corrections_kappa.json, read-only; `make fit`, `make fit-kappa`), a user file
(`escape-jax fit [--kappa] --write-default` writes it: the file named by an environment
variable if set, else one in the user data folder), and a `default_...` function that
reads the user file if there is one, else the shipped one. A file is read once per
process while it is unchanged, and what is written is checked to read back first.
"""

import errno
import functools
import json
import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from .._io.files import atomic_write, check_output
from .forms import Corrections, KappaCorrections


CORRECTIONS_FILE = "corrections.json"
"""The file name of the constant-acceleration coefficients (shipped and user)."""

CORRECTIONS_ENV = "ESCAPE_JAX_CORRECTIONS"
"""The environment variable naming a corrections file to use instead of the shipped one."""

KAPPA_CORRECTIONS_FILE = "corrections_kappa.json"
"""The file name of the finite-exhaust-velocity coefficients (shipped and user)."""

KAPPA_ENV = "ESCAPE_JAX_KAPPA_CORRECTIONS"
"""The environment variable naming a finite-exhaust-velocity corrections file."""


@dataclass(frozen=True)
class _Family:
    """One family's files: its class, file name, environment variable, and the words
    its messages use (`what` kind of file, the `escape-jax fit` `option` writing it)."""

    forms: type
    filename: str
    env: str
    what: str
    option: str


_SEED = _Family(Corrections, CORRECTIONS_FILE, CORRECTIONS_ENV, "corrections", "")
_KAPPA = _Family(
    KappaCorrections,
    KAPPA_CORRECTIONS_FILE,
    KAPPA_ENV,
    "finite-exhaust-velocity corrections",
    " --kappa",
)


def _family(kappa: bool) -> _Family:
    return _KAPPA if kappa else _SEED


def _user_path(family: _Family) -> Path:
    named = os.environ.get(family.env, "")
    if named:
        return Path(named).expanduser()
    import platformdirs

    return Path(platformdirs.user_data_dir("escape_jax")) / family.filename


@functools.cache
def _parse(family: _Family, text: str, where: str):
    """The coefficients in the JSON `text` (from `where`, for the message), once per text."""
    try:
        return family.forms.from_json(json.loads(text)["coefficients"])
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise ValueError(
            f"{where} is not an escape_jax {family.what} file (as `escape-jax "
            f"fit{family.option} --out` writes): {type(exc).__name__}: {exc}"
        ) from None


@functools.lru_cache(maxsize=8)
def _read_file(family: _Family, path: str, mtime_ns: int, size: int):
    return _parse(family, Path(path).read_text(), path)


def _shipped(family: _Family):
    text = resources.files("escape_jax").joinpath(family.filename).read_text()
    return _parse(family, text, f"the shipped {family.filename}")


def _default(family: _Family):
    """The coefficients of the file named by the family's variable, else of the user data
    file, else the shipped ones; a file is parsed once while it is unchanged."""
    path = _user_path(family)
    if os.environ.get(family.env, ""):
        if not path.is_file():
            raise FileNotFoundError(
                errno.ENOENT,
                f"{family.env} names no file (write one with `escape-jax fit{family.option} "
                f"--write-default`, or unset {family.env})",
                str(path),
            )
    elif not path.is_file():
        return _shipped(family)
    stat = path.stat()
    return _read_file(family, str(path.resolve()), stat.st_mtime_ns, stat.st_size)


def user_corrections_path(kappa: bool = False) -> Path:
    """Where `escape-jax fit --write-default` writes the coefficients, and where
    `default_corrections` looks first: the file named by $ESCAPE_JAX_CORRECTIONS if set,
    else `corrections.json` in the user data folder (`platformdirs.user_data_dir`).

    With `kappa=True`, those of the finite-exhaust-velocity forms (`escape-jax fit
    --kappa --write-default`, `default_kappa_corrections`): $ESCAPE_JAX_KAPPA_CORRECTIONS,
    else `corrections_kappa.json` in the same folder.
    """
    return _user_path(_family(kappa))


def save_user_corrections(payload: dict, kappa: bool = False) -> Path:
    """Write `payload` (the JSON of `escape-jax fit`, with its "coefficients") to
    `user_corrections_path(kappa)`, making its folder if needed; returns the path.

    The file is replaced atomically: a process reading it meanwhile sees the old or the
    new coefficients, never part of a file.
    """
    family = _family(kappa)
    family.forms.from_json(payload["coefficients"])  # refuse what could not be read back
    path = _user_path(family)
    check_output(path, "corrections")
    atomic_write(path, lambda tmp: tmp.write_text(json.dumps(payload, indent=1) + "\n"))
    return path


def default_corrections() -> Corrections:
    """The coefficients `corrected` uses by default: those of the file named by
    $ESCAPE_JAX_CORRECTIONS if set, else of the user data file if there is one (both
    written by `escape-jax fit --write-default`), else the shipped ones
    (escape_jax/corrections.json, read-only).

    A file is read once per process while it is unchanged (`corrected` calls this on
    every call); a rewritten file is read again.
    """
    return _default(_SEED)


def default_kappa_corrections() -> KappaCorrections:
    """The coefficients `corrected` uses for a finite `exhaust_velocity`: those of the
    file named by $ESCAPE_JAX_KAPPA_CORRECTIONS if set, else of the user data file
    `corrections_kappa.json` if there is one (both written by `escape-jax fit --kappa
    --write-default`), else the shipped ones (read-only). As `default_corrections`."""
    return _default(_KAPPA)


def shipped_corrections() -> Corrections:
    """The shipped coefficients (escape_jax/corrections.json, `make fit`)."""
    return _shipped(_SEED)


def shipped_kappa_corrections() -> KappaCorrections:
    """The shipped coefficients (escape_jax/corrections_kappa.json, `make fit-kappa`)."""
    return _shipped(_KAPPA)
