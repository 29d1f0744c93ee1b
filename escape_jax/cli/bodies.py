"""`escape-jax bodies`: the gravitational parameters known by name."""

from .._core.bodies import BODIES, RADII
from .._core.fields import document
from .output import print_json


def add_parser(sub) -> None:
    p = sub.add_parser("bodies", help="gravitational parameters known by name")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)


def run(args) -> int:
    if args.json:
        bodies = {name: {"mu": mu, "radius": RADII[name]} for name, mu in BODIES.items()}
        print_json(
            document({"bodies": bodies}, names=("mu",))
            | {"units": {"mu": "m^3/s^2", "radius": "m"}}
        )
    else:
        print(f"{'body':<10}{'mu, m^3/s^2':>22}{'mean radius, km':>18}")
        for name, mu in BODIES.items():
            print(f"{name:<10}{mu:>22.12g}{RADII[name] / 1e3:>18,.4f}")
    return 0
