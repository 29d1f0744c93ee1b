"""The `escape-jax` command: `build_parser` and `main`; a module per command
(solve, sweep, boundary, study, figures, fit, design, tradeoff, bodies), each with its
`add_parser(sub)` and `run(args)`, and the shared options (args) and printing (output).

Nothing here imports JAX: each command's `run` loads what it needs, so `--help` and
argument errors stay quick.
"""

import argparse
import sys

from .._core.fields import VERSION as __version__
from . import bodies, boundary, design, figures, fit, solve, study, sweep, tradeoff
from .args import attach_negative_values, Parser


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog="escape-jax",
        description="Escape from a circular orbit under constant tangential thrust: "
        "numeric solution against Battin's closed forms.",
    )
    parser.add_argument("--version", action="version", version=f"escape-jax {__version__}")
    parser.add_argument(
        "-v",
        "--verbose",
        action="store_true",
        help="also print what escape_jax logs (stages, resumed chunks, caches) to stderr",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    for command in (solve, sweep, boundary, study, figures, fit, design, tradeoff, bodies):
        command.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    import warnings

    argv = attach_negative_values(sys.argv[1:] if argv is None else list(argv))
    args = build_parser().parse_args(argv)
    max_steps = getattr(args, "max_steps", None)
    if isinstance(max_steps, int) and max_steps > _INT64_MAX:  # JAX cannot take it
        print(
            f"escape-jax {args.command}: error: argument --max-steps: must be at most "
            f"2^63 - 1, got {max_steps} (see escape-jax {args.command} --help)",
            file=sys.stderr,
        )
        raise SystemExit(2)  # as argparse's own argument errors
    if args.verbose:
        import logging

        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(logging.Formatter(f"escape-jax {args.command}: %(message)s"))
        logging.getLogger("escape_jax").addHandler(handler)
        logging.getLogger("escape_jax").setLevel(logging.INFO)

    default_show = warnings.showwarning

    def show(message, category, *rest, **kwargs):
        from .._workflows.sweep import SweepWarning

        if not issubclass(category, SweepWarning):
            return default_show(message, category, *rest, **kwargs)
        print(f"escape-jax {args.command}: warning: {message}", file=sys.stderr)

    try:
        with warnings.catch_warnings():
            warnings.showwarning = show
            return args.func(args)
    except (ValueError, RuntimeError) as exc:
        print(f"escape-jax {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # output piped into `head` and the like
        return 0
    except OSError as exc:  # a file or folder that cannot be read or written
        where = "" if exc.filename is None else f": {exc.filename}"
        notes = "".join(f"; {note}" for note in getattr(exc, "__notes__", ()))
        print(
            f"escape-jax {args.command}: error: {exc.strerror or exc}{where}{notes}",
            file=sys.stderr,
        )
        return 2
    except AssertionError:
        # JAX_PLATFORMS naming a platform without its device (cuda on a machine without
        # an NVIDIA GPU) leaves JAX with no backend, and it fails a bare assert.
        reason = _backend_failure()
        if reason is None:
            raise
        print(f"escape-jax {args.command}: error: {reason}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        print(f"escape-jax {args.command}: {exc or 'interrupted'}", file=sys.stderr)
        return 130


_INT64_MAX = 2**63 - 1


def _backend_failure() -> str | None:
    """Why JAX cannot start a backend, in words, or None if it can (or is not loaded)."""
    if "jax" not in sys.modules:
        return None
    import os

    import jax

    try:
        jax.devices()
    except Exception as exc:  # JAX's AssertionError, or its RuntimeError naming the backend
        platforms = os.environ.get("JAX_PLATFORMS", "")
        detail = f" ({exc})" if str(exc) else ""
        if not platforms:
            return f"JAX cannot start any backend{detail}"
        return (
            f"JAX cannot start the platform JAX_PLATFORMS={platforms!r}{detail}: this "
            "machine has no such device, or its JAX plugin is not installed (for NVIDIA "
            "GPUs: pip install 'escape_jax[cuda]'); unset JAX_PLATFORMS to use what is "
            "there, or set JAX_PLATFORMS=cpu"
        )
    return None
