"""Property-based tests: generated inputs through the Python API and the CLI.

The contract under test: an input gives either a correct result (equal to the plain
SI scalar path, which the rest of the suite validates against independent
integrations) or a clear refusal (`ValueError` naming the argument; in the CLI exit 2
with one line on stderr and no traceback). Never another exception, never a unit
dropped, never a masked or invalid element solved.

The number of examples per test is the hypothesis profile's (see conftest.py);
`ESCAPE_JAX_PROPERTY_EXAMPLES=N` runs N per test instead.
"""

import contextlib
import functools
import io
import json
import math
import os

import astropy.units as u
import jax
import jax.numpy as jnp
import numpy as np
import pint
import pytest
from hypothesis import event, example, given, HealthCheck, settings, strategies as st

import escape_jax as ej
from escape_jax._core.fields import header_name
from escape_jax._io import units as cli_units
from escape_jax.cli import main


UREG = pint.UnitRegistry()
# A batch and a scalar solve of the same eps agree to a few units in the last place, not
# bit for bit: with the XLA:CPU loop option (escape_jax._core.config) a lane's rounding can
# depend on its bucket's other lanes (measured: 6 ulps at eps = 0.016 beside 0.009; equal
# with ESCAPE_JAX_NO_XLA_TUNING=1). Anything a scheduling mistake could do is far larger.
ULPS = 1e-13
MAX_STEPS = 20_000  # eps below about 3e-5 is refused by the budget check: examples stay fast
EXAMPLES = int(os.environ.get("ESCAPE_JAX_PROPERTY_EXAMPLES", "0")) or None
PROFILE = settings(
    max_examples=EXAMPLES or 200,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)

# Unit, its factor to SI, and the argument it fits (None: fits none of them).
UNITS = [
    ("m/s^2", 1.0, "a"),
    ("mm/s^2", 1e-3, "a"),
    ("km/s^2", 1e3, "a"),
    ("m", 1.0, "r0"),
    ("km", 1e3, "r0"),
    ("au", 1.495978707e11, "r0"),
    ("m^3/s^2", 1.0, "mu"),
    ("km^3/s^2", 1e9, "mu"),
    ("s", 1.0, None),
    ("kg", 1.0, None),
]
ASTROPY = {"m/s^2": u.m / u.s**2, "mm/s^2": u.mm / u.s**2, "km/s^2": u.km / u.s**2, "au": u.au}
ASTROPY.update({"m^3/s^2": u.m**3 / u.s**2, "km^3/s^2": u.km**3 / u.s**2})

# Numbers of every kind: plausible ones, and the rest of float64 (negative, zero,
# subnormal, huge, inf, NaN).
PLAUSIBLE = {
    "a": st.floats(1e-3, 1e3),
    "r0": st.floats(0.5, 5.0),
    "mu": st.floats(0.5, 5.0),
}
ANY_FLOAT = st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True)


def number(name):
    return st.one_of(PLAUSIBLE[name], PLAUSIBLE[name], ANY_FLOAT, st.integers(-5, 10))


@st.composite
def argument(draw, name):
    """`(object, si, fits, masked)`: an input in some container or unit, its SI value,
    whether its unit fits the argument, and whether it is masked."""
    value = draw(number(name))
    kind = draw(st.sampled_from(["float", "np", "jnp", "list", "masked", "astropy", "pint"]))
    if kind in ("astropy", "pint"):
        unit, factor, fits = draw(st.sampled_from(UNITS))
        if kind == "astropy":
            obj = value * ASTROPY.get(unit, u.Unit(unit.replace("^", "")))
        else:
            obj = UREG.Quantity(value, unit.replace("^", "**"))
        with np.errstate(all="ignore"):
            si = np.float64(value) * factor
        return obj, si, fits == name, False
    if kind == "masked":
        masked = draw(st.booleans())
        return np.ma.masked_array([float(value)], mask=[masked]), float(value), True, masked
    box = {"float": float, "np": np.float64, "jnp": jnp.float64, "list": lambda x: [float(x)]}
    return box[kind](value), float(value), True, False


def reference(a, r0, mu):
    """The plain SI scalar path: its result, or the exception type it raises."""
    try:
        return ej.solve(float(a), float(r0), float(mu), max_steps=MAX_STEPS)
    except ValueError:
        return ValueError
    except ej.EscapeSolveError:
        return ej.EscapeSolveError


@PROFILE
@given(argument("a"), argument("r0"), argument("mu"))
def test_api_gives_the_scalar_result_or_refuses(a, r0, mu):
    args = {"a": a, "r0": r0, "mu": mu}
    try:
        result = ej.solve(a[0], r0[0], mu[0], max_steps=MAX_STEPS)
    except (ValueError, ej.EscapeSolveError) as exc:
        event(f"refused: {type(exc).__name__}")
        wrong_unit = [n for n, (_, _, ok, _) in args.items() if not ok]
        if wrong_unit:
            assert str(exc).startswith(f"{wrong_unit[0]} has unit"), exc
        elif any(m for *_, m in args.values()):
            assert "is masked" in str(exc), exc
        else:
            expected = reference(a[1], r0[1], mu[1])
            assert isinstance(exc, expected), (exc, expected)
        return
    assert all(ok for _, _, ok, _ in args.values()), "a unit that does not fit was accepted"
    flat = {k: np.asarray(getattr(result, k)).reshape(-1)[0] for k in ("status", "radius", "time")}
    if any(m for *_, m in args.values()):  # an array input: the element is reported masked
        assert flat["status"] == ej.Status.masked_input and math.isnan(flat["radius"])
        return
    expected = reference(a[1], r0[1], mu[1])
    if not isinstance(expected, ej.EscapeResult):  # an array input: a status, not an error
        assert result.shape == (1,), (result, expected)
        assert flat["status"] != ej.Status.ok and math.isnan(flat["radius"])
        return
    event("solved")
    assert flat["status"] == int(expected.status)
    for k in ("radius", "time"):
        np.testing.assert_allclose(flat[k], float(getattr(expected, k)), rtol=1e-12, err_msg=k)


@PROFILE
@given(st.lists(st.tuples(number("a"), number("r0"), number("mu")), min_size=1, max_size=4))
def test_batch_elements_equal_scalar_solves(rows):
    a, r0, mu = (np.array(c, dtype=np.float64) for c in zip(*rows))
    batch = ej.solve(a, r0, mu, max_steps=MAX_STEPS)
    for i in range(a.size):
        expected = reference(a[i], r0[i], mu[i])
        status = int(np.asarray(batch.status)[i])
        event("element solved" if isinstance(expected, ej.EscapeResult) else "element refused")
        if isinstance(expected, ej.EscapeResult):
            assert status == ej.Status.ok
            np.testing.assert_allclose(
                np.asarray(batch.radius)[i], float(expected.radius), rtol=ULPS
            )
        else:
            assert status != ej.Status.ok and math.isnan(np.asarray(batch.radius)[i])


# ---- the command line -------------------------------------------------------------

CLI_UNITS = {"a": ["", "m/s^2", "mm/s^2", "m/s2"], "r0": ["", "m", "km", "au"]}
CLI_UNITS["mu"] = ["", "m^3/s^2", "km^3/s^2"]
FACTORS = {"": 1.0, "m/s^2": 1.0, "m/s2": 1.0, "mm/s^2": 1e-3, "m": 1.0, "km": 1e3}
FACTORS.update({"au": 1.495978707e11, "m^3/s^2": 1.0, "km^3/s^2": 1e9})


@st.composite
def cli_value(draw, name):
    """A command-line value and the SI number it means (None: it must be refused)."""
    if draw(st.integers(0, 9)) == 0:  # any text without a digit: never a number
        return draw(st.text(max_size=12).filter(lambda t: not any(c.isdigit() for c in t))), None
    x = draw(st.one_of(PLAUSIBLE[name], number(name)))
    text = draw(st.sampled_from([repr(float(x)), f"{float(x):.6e}", f"{float(x):g}"]))
    valid = st.sampled_from(CLI_UNITS[name])
    unit = draw(st.one_of(valid, valid, st.sampled_from(["furlong", "kg", "m/s", "km/s^2"])))
    space = draw(st.sampled_from(["", " "]))
    if unit not in CLI_UNITS[name]:
        return text + space + unit, None
    return text + space + unit, float(text) * FACTORS[unit]


def run_cli(argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(argv)
        except SystemExit as exc:  # argparse
            code = exc.code
    return code, out.getvalue(), err.getvalue()


@PROFILE
@given(cli_value("a"), cli_value("r0"), cli_value("mu"))
def test_cli_solve_gives_the_result_or_one_line(a, r0, mu):
    argv = ["solve", "--a", a[0], "--r0", r0[0], "--mu", mu[0]]
    argv += ["--max-steps", str(MAX_STEPS), "--json"]
    code, out, err = run_cli(argv)
    meant = [a[1], r0[1], mu[1]]
    event(f"exit {code}")
    if code == 0:
        assert None not in meant, f"{argv} was accepted"
        expected = reference(*meant)
        assert isinstance(expected, ej.EscapeResult), (argv, expected)
        got = json.loads(out)
        assert got["numeric"]["radius"] == float(expected.radius)
        assert {k: got["inputs"][k] for k in ("a", "r0", "mu")} == dict(
            zip(("a", "r0", "mu"), meant)
        )
        return
    assert code == 2, (argv, code, err)
    assert err.count("\n") == 1 and "error:" in err and "Traceback" not in err, err
    if None not in meant:  # well-formed input: refused only where the API refuses it
        assert not isinstance(reference(*meant), ej.EscapeResult), (argv, err)


@pytest.mark.parametrize("body", ["", " ", "earth ", "EARTH", "vulcan", "mars"])
def test_cli_body_names(body):
    code, out, err = run_cli(["solve", "--a", "0.005", "--r0", "7000km", "--body", body, "--json"])
    if body.strip().lower() in ej.BODIES:
        assert code == 0 and json.loads(out)["inputs"]["mu"] == ej.BODIES[body.strip().lower()]
    else:
        assert code == 2 and f"unknown body {body!r}" in err


# ---- pairs files for `escape-jax sweep --pairs` -------------------------------------


@st.composite
def pairs_file(draw):
    """`(bytes, expected)`: a pairs CSV and the SI pairs it means (None: malformed)."""
    columns = draw(st.permutations(["a", "r0"] + draw(st.sampled_from([[], ["note"]]))))
    malformed = False
    if draw(st.integers(0, 7)) == 0:
        columns = columns + [draw(st.sampled_from(columns))]  # a duplicated name
        malformed = True
    rows, pairs = [], []
    for _ in range(draw(st.integers(1, 3))):
        # 1e-9: eps too small for the step budget, a pair that fails (exit 3).
        a = draw(st.one_of(PLAUSIBLE["a"], PLAUSIBLE["a"], PLAUSIBLE["a"], st.just(1e-9)))
        r0 = draw(PLAUSIBLE["r0"])
        unit = draw(st.sampled_from(["", "km"]))
        cells = {"a": repr(a), "r0": repr(r0) + unit, "note": draw(st.sampled_from(["x", "é"]))}
        row = [cells[c] for c in columns]
        damage = draw(st.integers(0, 9))
        if damage == 0:
            row.append("7000km")  # one cell too many (a decimal comma, say)
        elif damage == 1:
            row = row[:-1]  # one too few
        elif damage == 2:
            row[columns.index("a")] = ""
        malformed |= damage <= 2
        rows.append(row)
        pairs.append((a, r0 * (1e3 if unit else 1.0)))
    newline = draw(st.sampled_from(["\n", "\r\n"]))
    text = newline.join(",".join(r) for r in [columns, *rows]) + newline
    encoding = draw(st.sampled_from(["utf-8", "utf-8", "utf-8-sig", "utf-16", "latin-1"]))
    if encoding == "utf-16" or (encoding == "latin-1" and "é" in text):
        malformed = True
    return text.encode(encoding), None if malformed else pairs


@PROFILE
@given(pairs_file())
def test_cli_sweep_pairs_files(case):
    import csv
    import tempfile

    content, pairs = case
    with tempfile.TemporaryDirectory() as tmp:
        source, out = os.path.join(tmp, "pairs.csv"), os.path.join(tmp, "out.csv")
        with open(source, "wb") as f:
            f.write(content)
        argv = ["sweep", "--pairs", source, "--mu", "1", "--out", out, "--no-progress"]
        code, _, err = run_cli([*argv, "--max-steps", str(MAX_STEPS)])
        event(f"exit {code}")
        if pairs is None:
            assert code == 2 and err.count("\n") == 1 and "Traceback" not in err, err
            assert os.listdir(tmp) == ["pairs.csv"]  # nothing written
            return
        expected = [reference(a, r0, 1.0) for a, r0 in pairs]
        failed = sum(not isinstance(e, ej.EscapeResult) for e in expected)
        assert code == (3 if failed else 0), err
        with open(out, newline="") as f:
            rows = [{header_name(k)[0]: v for k, v in r.items()} for r in csv.DictReader(f)]
        assert len(rows) == len(pairs)
        for row, (a, r0), e in zip(rows, pairs, expected):
            assert float(row["a"]) == a and float(row["r0"]) == r0
            if isinstance(e, ej.EscapeResult):
                np.testing.assert_allclose(float(row["radius"]), float(e.radius), rtol=ULPS)
            else:
                assert row["radius"] == "" and row["status"] != "0"


# ---- units typed on the command line: case-sensitive, every SI prefix ---------------

# Each table of the command line's units and the SI unit its values are in.
UNIT_TABLES = {
    "ACCELERATION_UNITS": "m/s^2",
    "LENGTH_UNITS": "m",
    "MU_UNITS": "m^3/s^2",
    "FORCE_UNITS": "N",
    "MASS_UNITS": "kg",
    "SPEED_UNITS": "m/s",
    "TIME_UNITS": "s",
    "ANGLE_UNITS": "rad",
    "DURATION_UNITS": "s",
    "PERCENT_UNITS": "1",
}
SI_PREFIXES = ["", "q", "r", "y", "z", "a", "f", "p", "n", "u", "µ", "m", "c", "d", "da"]
SI_PREFIXES += ["h", "k", "M", "G", "T", "P", "E", "Z", "Y", "R", "Q"]
BASES = ["m", "N", "g", "s", "m/s^2", "m/s2", "m/s", "m^3/s^2", "m3/s2", "au", "rad", "deg"]
BASES += ["min", "h", "d", "%"]


def pint_unit(text):
    """pint's spelling: `m^3/s^2` and `m3/s2` -> `m**3/s**2`."""
    import re

    return re.sub(r"([A-Za-z])(\d)", r"\1**\2", text.replace("^", "**"))


@st.composite
def unit_text(draw, table):
    """A unit as a user might type it: one of the table's, or any SI prefix on any base,
    as written or with the case of one or of any of its letters changed."""
    if draw(st.booleans()):
        text = draw(st.sampled_from(sorted(getattr(cli_units, table))))
    else:
        text = draw(st.sampled_from(SI_PREFIXES)) + draw(st.sampled_from(BASES))
    letters = [i for i, c in enumerate(text) if c.isalpha()]
    case = draw(st.sampled_from(["as written", "one letter", "any letters"]))
    if case == "as written" or not letters:
        return text
    if case == "one letter":
        flip = {draw(st.sampled_from(letters))}
    else:
        flip = {i for i in letters if draw(st.booleans())}
    return "".join(c.swapcase() if i in flip else c for i, c in enumerate(text))


@st.composite
def typed_quantity(draw):
    table = draw(st.sampled_from(sorted(UNIT_TABLES)))
    return table, draw(unit_text(table))


@PROFILE
@given(typed_quantity(), st.floats(1e-3, 1e3), st.booleans())
def test_cli_units_mean_what_pint_reads(case, x, space):
    # pint is case-sensitive as SI is (MN a meganewton, mN a millinewton, AU an
    # absorbance unit): a unit the command line accepts must mean there what pint reads.
    table, unit = case
    text = repr(x) + (" " if space else "") + unit
    try:
        value = cli_units.parse_quantity(text, getattr(cli_units, table), "q")
    except ValueError as exc:
        event("refused")
        assert f"unknown unit {unit!r} in {text!r}" in str(exc), exc  # named as typed
        return
    event("accepted")
    expected = UREG.Quantity(x, pint_unit(unit)).to(pint_unit(UNIT_TABLES[table])).magnitude
    np.testing.assert_allclose(value, expected, rtol=1e-15, err_msg=f"{table}: {text}")


# ---- derivatives at inputs without a value ------------------------------------------

# A valid element of the generalised problem (mu = r0 = 1), and each kind of element
# without a value as changes to it: invalid numbers for every argument, an unbound start
# at or above the target energy, a true anomaly beyond a hyperbola's asymptote, r0 or
# the perigee inside the Earth, the propellant bound passed, the step budget exceeded.
VALID = {"a": 0.05, "r0": 1.0, "mu": 1.0, "exhaust_velocity": 5.0, "v_inf": 0.1}
VALID.update({"eccentricity": 0.1, "true_anomaly": 0.3, "max_propellant_fraction": 1.0})
NAN_OR_INF = st.sampled_from([math.nan, math.inf, -math.inf])
NEGATIVE = st.floats(max_value=0.0, exclude_max=True)
NOT_POSITIVE = st.one_of(st.floats(max_value=0.0), st.floats(0.0, 1e-310), NAN_OR_INF)
EARTH = {"mu": 3.986004418e14, "a": 0.05}
KINDS = (
    *(st.builds(lambda x, n=n: {n: x}, NOT_POSITIVE) for n in ("a", "r0", "mu")),
    st.builds(
        lambda x: {"exhaust_velocity": x},  # inf is constant acceleration
        st.one_of(st.floats(max_value=0.0), st.sampled_from([math.nan, -math.inf])),
    ),
    st.builds(lambda x: {"v_inf": x}, st.one_of(NEGATIVE, NAN_OR_INF)),
    st.builds(lambda x: {"eccentricity": x}, st.one_of(NEGATIVE, NAN_OR_INF)),
    st.builds(lambda x: {"eccentricity": x}, st.floats(1.5, 1e3)),  # energy above target
    st.builds(lambda x: {"eccentricity": x, "true_anomaly": math.pi}, st.floats(1.01, 1e3)),
    st.builds(lambda x: {"true_anomaly": x}, NAN_OR_INF),
    st.builds(
        lambda x: {"max_propellant_fraction": x},
        st.one_of(st.floats(max_value=0.0), st.floats(min_value=1.0, exclude_min=True), NAN_OR_INF),
    ),
    st.builds(lambda x: {"max_propellant_fraction": x}, st.floats(1e-9, 1e-3)),  # exhausted
    st.builds(lambda x: {**EARTH, "r0": x}, st.floats(1.0, 6.3e6)),
    st.builds(
        lambda x: {**EARTH, "r0": 7e6, "eccentricity": x, "true_anomaly": math.pi},
        st.floats(0.5, 0.99),
    ),  # fmt: skip
    st.builds(lambda x: {"a": x}, st.floats(1e-9, 1e-7)),  # over the step budget
)
WITHOUT_VALUE = st.sampled_from(KINDS).flatmap(lambda kind: kind)  # each kind alike
FLOATS = ("eps", *ej.QUANTITIES, "flight_path_angle", "propellant_fraction")


def derivatives(elements):
    """The value of every output at each element of `elements` (dicts of the arguments),
    its derivative with respect to each argument at the same element (forward mode: each
    element's outputs depend on its own inputs alone), the status, and the derivatives of
    `delta_v` by reverse mode."""
    args = {n: jnp.array([e[n] for e in elements]) for n in VALID}

    def result(args):
        return ej.solve(**args, max_steps=MAX_STEPS, throw=False)

    def outputs(args):
        r = result(args)
        return {q: getattr(r, q) for q in FLOATS}, r.status

    values, linear, status = jax.linearize(outputs, args, has_aux=True)
    grads = {q: {} for q in FLOATS}
    for n in VALID:
        direction = {k: jnp.zeros_like(v) if k != n else jnp.ones_like(v) for k, v in args.items()}
        for q, g in linear(direction).items():
            grads[q][n] = np.asarray(g)
    dv, pullback = jax.vjp(lambda args: result(args).delta_v, args)
    reverse = {n: np.asarray(g) for n, g in pullback(jnp.ones_like(dv))[0].items()}
    return {q: np.asarray(v) for q, v in values.items()}, grads, np.asarray(status), reverse


@functools.cache
def valid_derivatives():
    return derivatives([VALID] * 4)


@settings(PROFILE, max_examples=EXAMPLES or 25)
@given(st.lists(WITHOUT_VALUE, min_size=3, max_size=3))
@example([{"exhaust_velocity": -1.0}, {"eccentricity": 1.0, "v_inf": 0.0}, {"eccentricity": -0.1}])
@example([{"v_inf": -1.0}, {"max_propellant_fraction": 1e-4}, {"a": -1.0}])
def test_derivatives_are_nan_exactly_where_there_is_no_value(changes):
    # A derivative at an element without a value is NaN, never a number (a mask alone
    # gives 0), and every number keeps its derivative: NaN in a derivative exactly where
    # NaN in the value, for every output and every argument. The valid element in the
    # batch keeps the derivatives it has alone.
    values, grads, status, reverse = derivatives([VALID, *({**VALID, **c} for c in changes)])
    event(", ".join(sorted(ej.Status(int(s)).name for s in status[1:])))
    assert status[0] == ej.Status.ok and np.all(status[1:] != ej.Status.ok), status
    for q in FLOATS:
        for n, g in grads[q].items():
            np.testing.assert_array_equal(np.isnan(g), np.isnan(values[q]), err_msg=f"d{q}/d{n}")
    values, grads, status, reverse = derivatives([VALID, *({**VALID, **c} for c in changes)])


# ---- empty arrays for every argument; start orbits whose perigee crosses the surface ----

# Every array argument of solve, with a valid scalar value for it.
ARGUMENTS = {
    "a": 0.05,
    "r0": 7e6,
    "mu": ej.MU_EARTH,
    "exhaust_velocity": 3e4,
    "v_inf": 100.0,
    "eccentricity": 0.1,
    "true_anomaly": 0.5,
    "max_propellant_fraction": 0.9,
}


@settings(PROFILE, max_examples=EXAMPLES or 20)
@given(
    st.sampled_from(sorted(ARGUMENTS)),
    st.sampled_from([(0,), (0, 3), (2, 0)]),
    st.sampled_from(sorted(ARGUMENTS)),
    st.sampled_from([(), (1,), (2,)]),
)
def test_an_empty_array_for_any_argument_broadcasts_or_is_refused(name, empty, other, shape):
    # An empty array takes part in the broadcast like any array: an empty result of the
    # broadcast shape, or the broadcast refused; never the answer of another problem.
    kwargs = dict(ARGUMENTS)
    kwargs[name] = np.zeros(empty)
    if other != name:
        kwargs[other] = np.full(shape, ARGUMENTS[other])
    shapes = [np.shape(v) for v in kwargs.values()]
    try:
        expected = np.broadcast_shapes(*shapes)
    except ValueError:
        with pytest.raises(ValueError, match="broadcast"):
            ej.solve(**kwargs, throw=False)
        return
    r = ej.solve(**kwargs, throw=False)
    assert r.shape == expected and np.size(r.delta_v) == 0


R_EARTH = ej.RADII["earth"]


@settings(PROFILE, max_examples=EXAMPLES or 20)
@given(
    st.lists(
        st.tuples(
            st.floats(0.8, 4.0),  # r0 in Earth radii
            st.floats(0.0, 0.95),  # eccentricity
            st.floats(-math.pi, math.pi),  # true anomaly
        ),
        min_size=4,
        max_size=4,
    )
)
def test_a_start_orbit_whose_perigee_is_inside_the_body_is_refused(orbits):
    # The osculating perigee r0 (1 + e cos nu)/(1 + e) (r0 itself included) is checked
    # against Earth's mean radius: below it, Status.inside_body; above it, a result.
    r0, e, nu = (np.array(x) for x in zip(*orbits))
    r0 = r0 * R_EARTH
    perigee = r0 * (1 + e * np.cos(nu)) / (1 + e)
    margin = np.abs(perigee / R_EARTH - 1) > 1e-9  # not within rounding of the surface
    r = ej.solve(3.0, r0, eccentricity=e, true_anomaly=nu, max_steps=MAX_STEPS, throw=False)
    status = np.asarray(r.status)
    inside = (perigee < R_EARTH) | (r0 < R_EARTH)
    assert np.all((status == ej.Status.inside_body)[margin] == inside[margin])
    assert np.all(np.isfinite(np.asarray(r.delta_v))[margin] == ~inside[margin])
