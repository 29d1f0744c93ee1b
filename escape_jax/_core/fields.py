"""One table of what every output means: names, units, symbols, labels.

Every writer takes its names and units from here: the CSV headers (`radius [m]`), the
NetCDF and xarray attributes (CF conventions: `units`, `long_name`, and `flag_values` /
`flag_meanings` for the status), the JSON `units` block, the CLI's table and the
figures' axis labels. Units are written so that UDUNITS (CF) and pint both read them.

This module imports nothing heavy, so the command line can use it before JAX loads.
"""

import dataclasses
import enum
import importlib.metadata
import platform


try:
    VERSION = importlib.metadata.version("escape_jax")
except importlib.metadata.PackageNotFoundError:  # running from a source tree
    VERSION = "0.0.0"
"""The version of escape_jax (the package's `__version__`)."""

SCHEMA_VERSION = 1
"""Version of the JSON and file layouts below; raised when a key or column changes."""

CONVENTIONS = "CF-1.10"


@dataclasses.dataclass(frozen=True)
class Field:
    """What one input or output is.

    - `name`: the key everywhere (attribute, column, JSON key, NetCDF variable).
    - `long_name`: a phrase for people (CF `long_name`).
    - `symbol`: LaTeX for figures.
    - `unit`: the SI unit ("1" for a pure number, "" for a code with no unit).
    - `scale`: the unit of the dimensionless problem (`mu = r0 = 1`).
    - `label`: a short axis label, without the unit.
    """

    name: str
    long_name: str
    symbol: str
    unit: str
    scale: str
    label: str

    @property
    def header(self) -> str:
        """The CSV column header: the name, and the unit in brackets if it has one."""
        return f"{self.name} [{self.unit}]" if self.unit else self.name

    def axis_label(self, unit: str | None = None) -> str:
        """`"radius at escape $r$, m"` (or with another `unit`, e.g. `"km"`)."""
        unit = self.unit if unit is None else unit
        text = f"{self.label} {self.symbol}".strip()
        return f"{text}, {unit}" if unit not in ("", "1") else text


def _f(name, long_name, symbol, unit, scale, label=None) -> Field:
    return Field(name, long_name, symbol, unit, scale, long_name if label is None else label)


_BASE = [
    _f("a", "thrust acceleration", "$a$", "m/s^2", "mu/r0^2"),
    _f("r0", "radius at the start of the spiral", "$r_0$", "m", "r0", "initial orbit radius"),
    _f("mu", "gravitational parameter of the body", r"$\mu$", "m^3/s^2", "mu", "mu"),
    _f(
        "eps",
        "thrust acceleration over local gravity at r0",
        r"$\varepsilon = a r_0^2/\mu$",
        "1",
        "1",
        "",
    ),
    _f("path", "arc length flown to escape", "$S$", "m", "r0", "path to escape"),
    _f("radius", "distance from the centre at escape", "$r$", "m", "r0", "radius at escape"),
    _f("time", "time of flight to escape", "$t$", "s", "sqrt(r0^3/mu)", "time to escape"),
    _f(
        "delta_v",
        "characteristic velocity to escape, the integral of the thrust acceleration over time",
        r"$\Delta v$",
        "m/s",
        "sqrt(mu/r0)",
        "delta-v",
    ),
    _f("revolutions", "polar angle swept over 2 pi", "$N$", "1", "1", "revolutions to escape"),
    _f(
        "flight_path_angle",
        "flight-path angle above the local horizontal at escape",
        r"$\gamma$",
        "rad",
        "rad",
        "flight-path angle",
    ),
    _f(
        "propellant_fraction",
        "fraction of the initial mass spent at escape",
        r"$1 - m/m_0$",
        "1",
        "1",
        "propellant fraction",
    ),
    _f(
        "exhaust_velocity",
        "exhaust velocity of the engine",
        "$c$",
        "m/s",
        "sqrt(mu/r0)",
        "exhaust velocity",
    ),
    _f(
        "isp",
        "specific impulse: exhaust velocity over standard gravity 9.80665 m/s^2",
        r"$I_\mathrm{sp}$",
        "s",
        "sqrt(mu/r0)/g0",
        "specific impulse",
    ),
    _f(
        "v_inf",
        "target hyperbolic excess speed",
        r"$v_\infty$",
        "m/s",
        "sqrt(mu/r0)",
        "hyperbolic excess speed",
    ),
    _f(
        "eccentricity",
        "eccentricity of the initial orbit",
        "$e_0$",
        "1",
        "1",
        "initial eccentricity",
    ),
    _f(
        "true_anomaly",
        "true anomaly at the start of the spiral",
        r"$\nu_0$",
        "rad",
        "rad",
        "initial true anomaly",
    ),
    _f(
        "max_propellant_fraction",
        "largest fraction of the initial mass that may be spent",
        "",
        "1",
        "1",
    ),
    _f("c3", "target characteristic energy C3 = v_inf^2", "$C_3$", "m^2/s^2", "mu/r0", "C3"),
    _f("perigee", "perigee radius of the initial orbit", "$r_p$", "m", "r0", "perigee radius"),
    _f("apogee", "apogee radius of the initial orbit", "$r_a$", "m", "r0", "apogee radius"),
    _f(
        "perigee_altitude",
        "perigee altitude of the initial orbit above the body's mean radius",
        "$h_p$",
        "m",
        "r0",
        "perigee altitude",
    ),
    _f(
        "apogee_altitude",
        "apogee altitude of the initial orbit above the body's mean radius",
        "$h_a$",
        "m",
        "r0",
        "apogee altitude",
    ),
    _f(
        "start_speed",
        "speed at the start of the spiral (vis-viva on the initial orbit)",
        "$v_1$",
        "m/s",
        "sqrt(mu/r0)",
        "start speed",
    ),
    _f("thrust", "thrust of the engine", "$T$", "N", "", "thrust"),
    _f("mass", "initial mass of the spacecraft", "$m_0$", "kg", "", "initial mass"),
    _f(
        "sphere_of_influence",
        "Laplace radius of the body, a (mu/mu_primary)^(2/5)",
        r"$r_\mathrm{SOI}$",
        "m",
        "r0",
        "sphere of influence",
    ),
    _f(
        "beyond_sphere_of_influence",
        "whether the end point lies beyond the body's sphere of influence (Laplace "
        "radius): a note, the two-body answer stands",
        "",
        "",
        "",
        "beyond the sphere of influence",
    ),
    # The thrust strategies and their trade (`escape-jax tradeoff`).
    _f(
        "half_width",
        "half-width of the thrust arcs around periapsis, in true anomaly",
        r"$\nu_w$",
        "rad",
        "rad",
        "half-width of the arcs",
    ),
    _f(
        "max_apoapsis",
        "apoapsis radius beyond which the thrust stays on",
        r"$r_{a,\max}$",
        "m",
        "r0",
        "largest apoapsis of a coast",
    ),
    _f("thrust_angle", "thrust angle from the velocity", r"$\alpha$", "rad", "rad", "thrust angle"),
    _f("steering", "how the thrust is pointed (the steering law)", "", "", "", "steering"),
    _f("time_limit", "longest time of flight allowed", "", "s", "sqrt(r0^3/mu)", "time limit"),
    _f("delta_v_limit", "largest delta-v allowed", "", "m/s", "sqrt(mu/r0)", "delta-v limit"),
    _f("propellant_limit", "largest fraction of the mass to spend", "", "1", "1"),
    _f("pareto", "whether no other sample beats this one in propellant and time", "", "", ""),
    _f("status", "status code of the element (0: ok)", "", "", "", "status"),
    _f("status_name", "status of the element, as text", "", "", "", "status"),
    _f("num_steps", "integrator steps taken", "", "1", "1", "integrator steps"),
    # The applicability tables (`escape-jax study`, boundaries.csv).
    _f("quantity", "the compared quantity", "", "", "", "quantity"),
    _f("tol", "tolerance on |relative error|", "", "1", "1", "tolerance"),
    _f("eps_lo", "lower end of an eps interval where the closed form holds", "", "1", "1"),
    _f("eps_hi", "upper end of an eps interval where the closed form holds", "", "1", "1"),
    _f("a_lo_at_7000km", "lower end of that interval as thrust at r0 = 7000 km", "", "m/s^2", ""),
    _f("a_hi_at_7000km", "upper end of that interval as thrust at r0 = 7000 km", "", "m/s^2", ""),
]
FIELD_TABLE: dict[str, Field] = {f.name: f for f in _BASE}
"""Every input and output by name; see `field` for the derived comparison columns."""

SI_UNITS = {
    name: FIELD_TABLE[name].unit
    for name in (
        "a",
        "r0",
        "mu",
        "exhaust_velocity",
        "v_inf",
        "eccentricity",
        "true_anomaly",
        "max_propellant_fraction",
        "c3",
        "perigee",
        "apogee",
        "perigee_altitude",
        "apogee_altitude",
        "thrust",
        "mass",
        "isp",
    )
}
"""The SI unit in which each argument is taken (plain numbers are read in it)."""

QUANTITIES = ("path", "radius", "time", "delta_v", "revolutions")
"""The five quantities the seed compares with Battin's closed forms."""

FIELDS = (*QUANTITIES, "flight_path_angle")
"""The physical outputs of the seed's problem, in SI units (angles in radians)."""

OUTPUTS = (*FIELDS, "propellant_fraction")
"""Every physical output of a solve: `FIELDS` and the propellant fraction (0 for
constant acceleration)."""


class Status(enum.IntEnum):
    """Per-element status of a solve. `0` means the element holds a result.

    An integer code (in arrays and files) that prints by name: `str(Status(8))` is
    `"inside_body"`; `Status.inside_body.message` says what it means."""

    ok = 0
    max_steps_reached = 1
    invalid_input = 2
    solver_failed = 3
    no_escape = 4
    budget_exceeded = 5
    outside_validity = 6
    masked_input = 7
    inside_body = 8
    no_escape_needed = 9
    propellant_exhausted = 10
    unreachable_target = 11

    @property
    def message(self) -> str:
        return _MESSAGES[self]

    def __str__(self) -> str:
        return self.name

    def __format__(self, spec: str) -> str:
        # By name (`f"{status}"`, `f"{status:>12}"`); a number format gives the code.
        if spec and spec[-1] in "bcdnoxX":
            return int.__format__(self, spec)
        return format(self.name, spec)


_MESSAGES = {
    Status.ok: "ok",
    Status.max_steps_reached: (
        "the integrator reached max_steps before escape; the truncated result was "
        "discarded (raise `max_steps`)"
    ),
    Status.invalid_input: (
        "a, r0 and mu must be positive, finite, normal float64 numbers, and so must eps = "
        "a r0^2/mu; the engine, orbit and target parameters must lie in their ranges"
    ),
    Status.solver_failed: "the ODE solver failed (step size collapsed or non-finite state)",
    Status.no_escape: (
        "the thrust cannot take the spacecraft to the target: the run in time reached its "
        "delta-v bound without escaping (radial thrust below its critical acceleration, eps "
        "= 1/8; a law with little of its thrust along the velocity), a coast on perigee arcs "
        "is unbound and never returns to periapsis, or the law never raises the energy"
    ),
    Status.budget_exceeded: (
        "eps is so small that the revolutions needed exceed the step budget (raise `max_steps`)"
    ),
    Status.outside_validity: (
        "Battin's closed forms do not apply for eps >= 1/sqrt(20) ~ 0.2236 "
        "(they give zero or negative values); the closed forms are not applicable away from "
        "the seed's case (constant acceleration, circular start, escape at zero energy)"
    ),
    Status.masked_input: "an input is masked (numpy.ma): no value to solve for",
    Status.inside_body: (
        "r0, or the perigee of the start orbit, is inside the body whose gravitational "
        "parameter mu is (below its mean radius)"
    ),
    Status.no_escape_needed: (
        "the initial orbit is not bound (eccentricity >= 1) and already has the target "
        "energy: there is no spiral to fly"
    ),
    Status.propellant_exhausted: (
        "the propellant runs out (or exceeds max_propellant_fraction) before the target "
        "energy is reached; the truncated result was discarded (refused before integrating "
        "where even an impulsive burn at the perigee needs more than c ln(1/(1 - "
        "max_propellant_fraction)), or a mass ratio m0/m beyond float64's 2^53)"
    ),
    Status.unreachable_target: (
        "escape_jax.design: no input in the searched range gives the target (e.g. a "
        "delta_v at or below the impulsive limit (sqrt(2) - 1) v0 or above v0 for constant "
        "acceleration from a circular orbit, or a time longer than eps >= 1e-7 allows); "
        "the value is NaN"
    ),
}


def status_attrs() -> dict:
    """CF attributes of a status variable: `flag_values` and `flag_meanings`."""
    return {
        "long_name": FIELD_TABLE["status"].long_name,
        "flag_values": [int(s) for s in Status],
        "flag_meanings": " ".join(s.name for s in Status),
    }


APPROXIMATIONS = {"battin": "Battin's closed form", "corrected": "corrected closed form"}


def field(name: str) -> Field:
    """The `Field` of `name`, including the comparison columns.

    `battin_radius` and `corrected_radius` have the radius's unit;
    `relative_error_radius` and `corrected_relative_error_radius` are pure numbers,
    `(numeric - approximation) / numeric`.
    """
    if name in FIELD_TABLE:
        return FIELD_TABLE[name]
    for prefix, what in (("corrected_relative_error_", "corrected"), ("relative_error_", "battin")):
        if name.startswith(prefix) and name[len(prefix) :] in FIELD_TABLE:
            base = FIELD_TABLE[name[len(prefix) :]]
            return _f(
                name,
                f"relative error of the {APPROXIMATIONS[what]} for the {base.label}, "
                "(numeric - approximation) / numeric",
                base.symbol,
                "1",
                "1",
                f"relative error of the {base.label}",
            )
    for what, text in APPROXIMATIONS.items():
        prefix = f"{what}_"
        if name.startswith(prefix) and name[len(prefix) :] in FIELD_TABLE:
            base = FIELD_TABLE[name[len(prefix) :]]
            return dataclasses.replace(base, name=name, long_name=f"{base.long_name} ({text})")
    raise KeyError(f"no field named {name!r}")


def units(names) -> dict[str, str]:
    """`{name: SI unit}` for the named fields that have a unit."""
    return {n: field(n).unit for n in names if field(n).unit}


def header_name(header: str) -> tuple[str, str | None]:
    """`"r0 [km]"` -> `("r0", "km")`; `"r0"` -> `("r0", None)`."""
    header = header.strip()
    if header.endswith("]") and "[" in header:
        name, _, unit = header[:-1].partition("[")
        return name.strip(), unit.strip()
    return header, None


def versions() -> dict[str, str]:
    """The versions of escape_jax and what its numbers depend on."""
    out = {}
    for package in ("escape_jax", "jax", "jaxlib", "diffrax", "equinox", "numpy"):
        try:
            out[package] = importlib.metadata.version(package)
        except importlib.metadata.PackageNotFoundError:
            out[package] = "unknown"
    out["python"] = platform.python_version()
    return out


def document(payload: dict, *, names=(), settings: dict | None = None) -> dict:
    """A JSON object as every escape_jax output writes it.

    `schema_version` first, then `payload`, then `units` (for the `names` given),
    `versions` and, if given, the solve `settings`.
    """
    out = {"schema_version": SCHEMA_VERSION, **payload}
    out["units"] = units(names)
    out["versions"] = versions()
    if settings is not None:
        out["settings"] = settings
    return out


def history(settings: dict) -> str:
    """A CF `history` line: what made the file, with which versions and settings."""
    v = versions()
    made = ", ".join(f"{k} {v[k]}" for k in ("escape_jax", "jax", "diffrax", "equinox"))
    given = ", ".join(f"{k}={value}" for k, value in settings.items())
    return f"made by {made}; settings: {given}"
