"""`escape-jax figures`: every figure of the study, into a folder."""


def add_parser(sub) -> None:
    p = sub.add_parser("figures", help="every figure of the study, into a folder")
    p.add_argument("--out", default="escape-figures", help="folder to write")
    p.add_argument("--format", default="png", choices=("png", "svg", "pdf"))
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=run)


def run(args) -> int:
    from .._workflows.study import run_study

    summary = run_study(args.out, fmt=args.format, tables=False, progress=not args.no_progress)
    figures = [f for f in summary["files"] if f.endswith(f".{args.format}")]
    print(f"Wrote {len(figures)} figures to {summary['out']}/: " + ", ".join(figures))
    return 0
