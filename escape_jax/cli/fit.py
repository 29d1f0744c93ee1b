"""`escape-jax fit`: fit the corrected closed forms (optax), with `--kappa` those for a
finite exhaust velocity."""

import json
import math
from pathlib import Path

from .._core import defaults
from .._core.fields import document
from .args import add_max_steps
from .output import print_json


def add_parser(sub) -> None:
    p = sub.add_parser("fit", help="fit the corrected closed forms (optax)")
    p.add_argument(
        "--kappa",
        action="store_true",
        help="fit the forms for a finite exhaust velocity over (eps, kappa = v0/c) instead "
        "(the shipped escape_jax/corrections_kappa.json; defaults: eps in "
        f"[{defaults.DEFAULT_KAPPA_FIT_EPS_RANGE[0]:g}, "
        f"{defaults.DEFAULT_KAPPA_FIT_EPS_RANGE[1]:g}], --degree "
        f"{defaults.DEFAULT_KAPPA_FIT_DEGREE}, --samples {defaults.DEFAULT_KAPPA_FIT_SAMPLES}, "
        f"--holdout {defaults.DEFAULT_KAPPA_FIT_HOLDOUT})",
    )
    p.add_argument("--eps-min", type=float, default=None, dest="eps_min")
    p.add_argument("--eps-max", type=float, default=None, dest="eps_max")
    p.add_argument(
        "--kappa-min",
        type=float,
        default=defaults.DEFAULT_KAPPA_FIT_KAPPA_RANGE[0],
        dest="kappa_min",
        help="with --kappa: the smallest kappa = v0/c (default 0: constant acceleration)",
    )
    p.add_argument(
        "--kappa-max",
        type=float,
        default=defaults.DEFAULT_KAPPA_FIT_KAPPA_RANGE[1],
        dest="kappa_max",
        help="with --kappa: the largest kappa "
        f"(default {defaults.DEFAULT_KAPPA_FIT_KAPPA_RANGE[1]:g})",
    )
    p.add_argument("--degree", type=int, default=None)
    p.add_argument(
        "--ripple-degree",
        type=int,
        default=None,
        dest="ripple_degree",
    )
    p.add_argument(
        "--kappa-degree",
        type=int,
        default=defaults.DEFAULT_KAPPA_FIT_KAPPA_DEGREE,
        dest="kappa_degree",
        help="with --kappa: the degree in kappa of the smooth series and the phase",
    )
    p.add_argument(
        "--ripple-kappa-degree",
        type=int,
        default=defaults.DEFAULT_KAPPA_FIT_RIPPLE_KAPPA_DEGREE,
        dest="ripple_kappa_degree",
        help="with --kappa: the degree in kappa of the ripple amplitudes",
    )
    p.add_argument("--samples", type=int, default=None)
    p.add_argument("--holdout", type=int, default=None)
    p.add_argument("--optimizer", choices=("lbfgs", "adam"), default=defaults.DEFAULT_FIT_OPTIMIZER)
    p.add_argument(
        "--learning-rate",
        type=float,
        default=defaults.DEFAULT_FIT_LEARNING_RATE,
        dest="learning_rate",
    )
    p.add_argument("--steps", type=int, default=defaults.DEFAULT_FIT_STEPS)
    p.add_argument("--seed", type=int, default=defaults.DEFAULT_FIT_SEED)
    add_max_steps(p)
    p.add_argument("--out", help="write the coefficients and errors as JSON here")
    p.add_argument(
        "--write-default",
        action="store_true",
        dest="write_default",
        help="write the coefficients where escape_jax.default_corrections() reads them: "
        "$ESCAPE_JAX_CORRECTIONS if set, else corrections.json in the user data folder "
        "(never the shipped escape_jax/corrections.json: refresh that with --out); with "
        "--kappa, where default_kappa_corrections() reads them: "
        "$ESCAPE_JAX_KAPPA_CORRECTIONS, else corrections_kappa.json there",
    )
    p.add_argument("--json", action="store_true")
    # --kappa has defaults of its own: the options left out are filled by _resolve_fit.
    p.set_defaults(func=run, resolve=_resolve_fit)


_FIT_DEFAULTS = {
    "eps_min": float(defaults.DEFAULT_FIT_RANGE[0]),
    "eps_max": float(defaults.DEFAULT_FIT_RANGE[1]),
    "degree": int(defaults.DEFAULT_FIT_DEGREE),
    "ripple_degree": int(defaults.DEFAULT_FIT_RIPPLE_DEGREE),
    "samples": int(defaults.DEFAULT_FIT_SAMPLES),
    "holdout": int(defaults.DEFAULT_FIT_HOLDOUT),
}


_KAPPA_FIT_DEFAULTS = {
    "eps_min": defaults.DEFAULT_KAPPA_FIT_EPS_RANGE[0],
    "eps_max": defaults.DEFAULT_KAPPA_FIT_EPS_RANGE[1],
    "degree": defaults.DEFAULT_KAPPA_FIT_DEGREE,
    "ripple_degree": defaults.DEFAULT_KAPPA_FIT_RIPPLE_DEGREE,
    "samples": defaults.DEFAULT_KAPPA_FIT_SAMPLES,
    "holdout": defaults.DEFAULT_KAPPA_FIT_HOLDOUT,
}


def _resolve_fit(args) -> None:
    """The options left out take the defaults of the fit asked for (`--kappa` or not)."""
    for name, value in (_KAPPA_FIT_DEFAULTS if args.kappa else _FIT_DEFAULTS).items():
        if getattr(args, name) is None:
            setattr(args, name, value)


def run(args) -> int:
    import optax

    from .._io.files import atomic_write, check_output
    from .._workflows.corrections import save_user_corrections, user_corrections_path
    from .._workflows.fit import fit_corrections

    kappa = args.kappa
    # Before the fit (minutes): a file that cannot be written would lose it.
    if args.out:
        check_output(Path(args.out), "--out")
    if args.write_default:
        check_output(user_corrections_path(kappa), "--write-default")
    optimizer = {"lbfgs": optax.lbfgs(), "adam": optax.adam(args.learning_rate)}[args.optimizer]
    names = ["eps_min", "eps_max", "degree", "ripple_degree", "samples", "holdout"]
    names += ["optimizer", "steps", "seed"]
    if kappa:
        from .._workflows.fit_kappa import fit_kappa_corrections

        res = fit_kappa_corrections(
            (args.eps_min, args.eps_max),
            (args.kappa_min, args.kappa_max),
            degree=args.degree,
            kappa_degree=args.kappa_degree,
            ripple_degree=args.ripple_degree,
            ripple_kappa_degree=args.ripple_kappa_degree,
            samples=args.samples,
            holdout=args.holdout,
            optimizer=optimizer,
            steps=args.steps,
            seed=args.seed,
            max_steps=args.max_steps,
        )
        names[2:2] = ["kappa_min", "kappa_max"]
        names[6:6] = ["kappa_degree", "ripple_kappa_degree"]
        lo, hi = args.eps_min, args.eps_max
        edges = [
            lo,
            *(10.0**k for k in range(math.ceil(math.log10(lo)), 1) if lo < 10.0**k < hi),
            hi,
        ]
        table = res.fit.error_table(eps_edges=edges)
        extra = {
            "holdout_error_table": {
                k: [[None if math.isnan(x) else float(x) for x in row] for row in v]
                if v.ndim == 2
                else v.tolist()
                for k, v in table.items()
            },
            "seconds": {"fit": res.seconds, "solves": res.solve_seconds},
        }
        final_loss = float(res.history.min()) if res.history.size else None
    else:
        res = fit_corrections(
            (args.eps_min, args.eps_max),
            degree=args.degree,
            ripple_degree=args.ripple_degree,
            samples=args.samples,
            holdout=args.holdout,
            optimizer=optimizer,
            steps=args.steps,
            seed=args.seed,
            max_steps=args.max_steps,
        )
        extra = {
            "asymptotics": {k: {"value": v, "error": e} for k, (v, e) in res.asymptotics.items()},
        }
        final_loss = float(res.history[-1]) if res.history.size else None
    settings = {k: getattr(args, k) for k in names}
    if kappa:
        settings["overshoot"] = defaults.DEFAULT_KAPPA_FIT_OVERSHOOT
    payload = document(
        {
            "coefficients": res.corrections.to_json(),
            "holdout_error": res.holdout_error,
            "train_error": res.train_error,
            **extra,
            "settings": settings,
            "final_loss": final_loss,
        }
    )
    targets = [args.out] if args.out else []
    for path in targets:
        atomic_write(Path(path), lambda tmp: tmp.write_text(json.dumps(payload, indent=1) + "\n"))
    if args.write_default:
        targets.append(str(save_user_corrections(payload, kappa)))
    if args.json:
        print_json(payload)
        return 0
    over = f" and kappa in [{args.kappa_min:g}, {args.kappa_max:g}]" if kappa else ""
    print(
        f"Fitted on {args.samples} log-uniform eps in [{args.eps_min:g}, {args.eps_max:g}]"
        f"{over} in {res.seconds:.0f} s ({args.optimizer}, {args.steps} steps, final loss "
        f"{payload['final_loss']:.3e})"
    )
    print("worst |relative error| on", args.holdout, "held-out", "pairs:" if kappa else "eps:")
    for q in ("radius", "time", "delta_v", "revolutions", *(("path",) if kappa else ())):
        print(f"  {q:<12}{res.holdout_error[q]:.2e}")
    if not kappa:
        print("asymptotic constants of the exact solution as eps -> 0:")
        for name, (v, e) in res.asymptotics.items():
            print(f"  {name:<28}{v:.5f} +/- {e:.5f}")
    if targets:
        print("wrote " + ", ".join(targets))
    return 0
