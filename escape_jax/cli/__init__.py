"""The `escape-jax` command: `build_parser` and `main`; a module per command
(solve, sweep, boundary, study, figures, fit, design, bodies), each with its
`add_parser(sub)` and `run(args)`, and the shared options (args) and printing (output).

Nothing here imports JAX: each command's `run` loads what it needs, so `--help` and
argument errors stay quick.
"""

import argparse
import sys

from .._core.fields import VERSION as __version__
from . import bodies, boundary, design, figures, fit, solve, study, sweep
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
    for command in (solve, sweep, boundary, study, figures, fit, design, bodies):
        command.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    import warnings

    argv = attach_negative_values(sys.argv[1:] if argv is None else list(argv))
    args = build_parser().parse_args(argv)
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
    except KeyboardInterrupt as exc:
        print(f"escape-jax {args.command}: {exc or 'interrupted'}", file=sys.stderr)
        return 130
