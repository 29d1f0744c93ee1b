"""`solve`, the one front door: validate once, build the problem, pick the engine, solve
every distinct trajectory through the one derivative rule, rescale to SI."""

import math
from collections.abc import Sequence

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import ArrayLike

from ._core import x64 as _x64  # noqa: F401 (switches JAX to 64-bit floats; see _x64)
from ._core.bodies import MU_EARTH
from ._core.defaults import (
    DEFAULT_ATOL as DEFAULT_ATOL,
    DEFAULT_BUCKET_SIZE as DEFAULT_BUCKET_SIZE,
    DEFAULT_MAX_STEPS as DEFAULT_MAX_STEPS,
    DEFAULT_RTOL as DEFAULT_RTOL,
    MIN_TOL as MIN_TOL,
)
from ._core.inputs import all_inputs, law_inputs, ORBIT_DEFAULTS, positive_integer, v_inf_of_c3
from ._core.problem import Problem
from ._core.result import EscapeResult, EscapeSolveError, Status, without_value
from ._core.steering import AbstractSteering, is_tangential
from ._core.throttle import AbstractThrottle
from ._engines.base import AbstractEngine
from ._engines.derivative import dimensionless, OnRows
from ._engines.diffrax import DiffraxEngine
from ._engines.fast import FastEngine
from ._engines.multirev_engine import MultirevEngine
from ._physics.arclength import ArcLength
from ._physics.cartesian import Cartesian
from ._physics.estimates import problem_revolutions, problem_steps
from ._physics.formulation import AbstractBatchedFormulation, AbstractFormulation, COL
from ._physics.tableaus import Vern9


# The diffrax solvers the fast engines run, and their names in `rk.METHODS`. Dopri8
# stays the default at every tolerance: Vern9 takes up to 13% fewer steps at rtol 1e-14
# and 1e-15 but 16 field evaluations a step to Dopri8's 13, and was 1.2-1.3x slower at
# matched accuracy on the CPU (benchmarks/bench_order.py, benchmarks/README.md).
_FAST_METHODS = {dfx.Dopri8: "dopri8", Vern9: "vern9"}

ENGINES = ("auto", "multirev", "fast", "diffrax")
"""The engines `solve(..., engine=...)` takes by name."""

DEFAULT_ACCURACY = 1e-9
"""The accuracy the fast engines' default tolerances are set for away from the seed's
case (every output relative, the flight-path angle in rad;
`benchmarks/accuracy_general.py`)."""


def _engine(engine, problem, formulation, solver, controller, rtol, atol, max_steps, accuracy):
    """The engine of a solve (see `solve`'s `engine`)."""
    if accuracy is not None:
        if isinstance(accuracy, (str, bytes)) or not 1e-14 <= _as_float(accuracy) < 1e-2:
            raise ValueError(
                f"accuracy must be a relative accuracy between 1e-14 and 1e-2, got "
                f"accuracy={accuracy!r}"
            )
        if (rtol, atol) != (DEFAULT_RTOL, DEFAULT_ATOL):
            raise ValueError(
                f"give accuracy or rtol/atol, not both (got accuracy={accuracy!r}, "
                f"rtol={rtol!r}, atol={atol!r})"
            )
    if isinstance(engine, AbstractEngine):
        if accuracy is not None:
            raise ValueError(_NOT_CALIBRATED)
        return engine
    if engine not in ENGINES:
        raise ValueError(
            f"engine must be one of {', '.join(map(repr, ENGINES))}, got engine={engine!r}"
        )
    form = formulation.for_problem(problem)
    batched = isinstance(form, AbstractBatchedFormulation)
    fast_ok = batched and type(solver) in _FAST_METHODS and controller is None
    if engine in ("fast", "multirev") and not fast_ok:
        raise ValueError(
            f"engine={engine!r} integrates the arc-length system (the energy system away "
            "from the seed's case) with Dopri8 or Vern9 and the PID controller on "
            f"rtol/atol; use engine='diffrax' for formulation={formulation!r}, "
            f"solver={solver!r}, controller={controller!r}"
        )
    if engine == "diffrax" or not fast_ok:
        if accuracy is not None:
            raise ValueError(_NOT_CALIBRATED)
        if controller is None:
            controller = dfx.PIDController(rtol=rtol, atol=atol)
        if problem.throttle is not None and not isinstance(form, Cartesian):
            # Coasts through diffrax: arc by arc in time, the run of record (a trajectory
            # past its propellant bound is found so on its results).
            form = Cartesian().for_problem(problem)
        return DiffraxEngine(form, solver, controller, max_steps)
    method = _FAST_METHODS[type(solver)]
    if accuracy is not None and method != "dopri8":
        raise ValueError(_NOT_CALIBRATED)
    defaults = (rtol, atol) == (DEFAULT_RTOL, DEFAULT_ATOL)
    if accuracy is not None:
        direct = FastEngine(float(rtol), float(atol), max_steps, method, float(accuracy))
    elif not problem.is_seed and defaults and method == "dopri8":
        direct = FastEngine(
            float(rtol), float(atol), max_steps, method, DEFAULT_ACCURACY, DEFAULT_RTOL
        )
    else:
        direct = FastEngine(float(rtol), float(atol), max_steps, method)
    return direct if engine == "fast" else MultirevEngine(direct)


_NOT_CALIBRATED = (
    "accuracy= is calibrated for the fast and multi-revolution engines (arc-length or "
    "energy system, Dopri8, no controller of one's own); use rtol/atol with other settings"
)


def _as_float(x) -> float:
    try:
        return float(x)
    except (TypeError, ValueError):
        return math.nan


def _check_settings(rtol, atol, max_steps) -> int:
    max_steps = positive_integer("max_steps", max_steps)
    for name, tol in (("rtol", rtol), ("atol", atol)):
        if isinstance(tol, (str, bytes)) or not 0 < _as_float(tol) < 1:
            raise ValueError(
                f"{name} must be a number between 0 and 1 (exclusive; the state starts at "
                f"zero in three components, so atol=0 leaves no error scale), got {name}={tol!r}"
            )
        if _as_float(tol) < MIN_TOL:
            raise ValueError(
                f"{name}={tol!r} is below what float64 can resolve: each step's error cannot "
                f"fall below about 1e-16 of the state, so the integrator would spend its whole "
                f"step budget; use {name} >= {MIN_TOL:g}"
            )
    return max_steps


def _describe(problem: Problem, i: int) -> str:
    """`eps=0.001` (and the other active parameters) of element `i`."""
    return ", ".join(f"{n}={float(x[i]):.6g}" for n, x in problem.columns.items())


def _element(problem: Problem, i: int) -> Problem:
    return jax.tree.map(lambda x: x[i : i + 1], problem)


def _budget_message(problem: Problem, i: int, run: AbstractEngine, max_steps: int) -> str:
    one = _element(problem, i)
    revs = float(problem_revolutions(one)[0])
    steps = float(run.estimated_steps(one)[0])
    return (
        f"{_describe(problem, i)} needs about {revs:,.0f} revolutions, roughly {steps:,.0f} "
        f"integrator steps, over the step budget max_steps={max_steps:,}. Pass "
        f"max_steps={2 ** math.ceil(math.log2(steps)):,} (CLI: --max-steps) to raise it; "
        "run time grows like 1/eps."
    )


def _failure_message(problem, i, status: Status, formulation, max_steps: int) -> str:
    message = f"no result for {_describe(problem, i)}: {status.message}"
    one = _element(problem, i)
    expected = float(problem_steps(one, formulation.for_problem(one))[0])
    if status == Status.max_steps_reached and expected < max_steps / 4:
        message += (
            f". About {expected:,.0f} steps were expected at the default tolerances and the "
            f"budget was {max_steps:,}: the tolerances are more likely too tight than the "
            "budget too small (loosen rtol/atol)"
        )
    return message


# The array work around the bucket solves, each one compiled function: as eager
# operations it took about 50 dispatches a call (about 5 ms for one trajectory) and 90
# small compilations on a first call.
_problem = jax.jit(Problem.from_si)


@eqx.filter_jit
def _estimated_steps(run, problem):
    return run.estimated_steps(problem)


@eqx.filter_jit
def _sort_key(run, rows, layout):
    # What the rows of a generalised problem are sorted by: steps grow like 1/key. One
    # compiled function (eagerly, about 30 operations: as many compilations on a first
    # call).
    return 1.0 / run.estimated_steps(Problem.from_rows(jnp.asarray(rows), layout))


@eqx.filter_jit
def _prepare(problem, bad, run, max_steps):
    flat_bad = bad.reshape(-1)
    over = jnp.where(flat_bad, False, run.estimated_steps(problem) > max_steps)
    skip = flat_bad | over  # solved cheaply (eps = 1, the defaults), then discarded
    if problem.is_seed:
        return over, jnp.where(skip, 1.0, problem.eps)
    rows = problem.rows()
    layout = problem.layout
    # eps = 1, the problem's defaults, and a law's parameters at 1 (at 0 a law may be no
    # trajectory at all: a half-width of 0 never fires the engine, and its run would
    # take the whole step budget, holding up its bucket).
    laws = layout.width - len(layout.active)
    dummy = jnp.array([1.0] + [0.0] * (len(layout.active) - 1) + [1.0] * laws)
    if problem.laws and rows.shape[0]:
        # Better still, the first valid element's row: a trajectory of the bucket's kind.
        dummy = jnp.where(jnp.any(~skip), rows[jnp.argmax(~skip)], dummy)
    return over, jnp.where(skip[:, None], dummy, rows)


@jax.jit
def _status(out, bad, input_code, over, max_pf):
    code = out[:, COL["code"]].astype(jnp.int32)
    exhausted = out[:, COL["propellant_fraction"]] > jnp.broadcast_to(max_pf, bad.shape).reshape(-1)
    code = jnp.where((code == Status.ok) & exhausted, Status.propellant_exhausted, code)
    status = jnp.where(bad.reshape(-1), input_code.reshape(-1), code)
    return jnp.where(over, Status.budget_exceeded, status).reshape(bad.shape).astype(jnp.int32)


@eqx.filter_jit
def _assemble(
    out, a, r0, mu, bad, over, status, inputs, constant_acceleration: bool
) -> EscapeResult:
    ok = status == Status.ok
    shape = bad.shape
    # NaN in value and in every derivative where an element has no result: the masks
    # below would give a derivative of 0 there (`without_value`).
    lost = without_value(~ok, a, r0, mu, *inputs)

    def col(name):
        return jnp.where(ok, out[:, COL[name]].reshape(shape), jnp.nan) + lost

    v0 = jnp.sqrt(mu / r0)
    time = col("time") * r0 / v0
    # Constant acceleration: the delta-v is `a t` exactly.
    delta_v = a * time if constant_acceleration else col("delta_v") * v0
    return EscapeResult(
        eps=jnp.where(bad, jnp.nan, a * r0**2 / mu) + without_value(bad, a, r0, mu, *inputs),
        path=col("path") * r0,
        radius=col("radius") * r0,
        time=time,
        delta_v=delta_v,
        revolutions=col("revolutions"),
        flight_path_angle=col("flight_path_angle"),
        status=status,
        # 0 for an element never solved (another row stood in for it).
        num_steps=jnp.where(
            bad | over.reshape(shape), 0, out[:, COL["num_steps"]].reshape(shape)
        ).astype(jnp.int32),
        propellant_fraction=col("propellant_fraction"),
    )


def _propellant_bound(form, max_pf, input_code):
    # The largest propellant bound of the batch's valid elements: one NaN bound must not
    # spoil its neighbours' runs. Each element is then checked against its own (the
    # fraction only grows along a trajectory).
    if max_pf is None:
        return form
    if isinstance(max_pf, jax.core.Tracer) or isinstance(input_code, jax.core.Tracer):
        return form
    valid = np.asarray(input_code) == Status.ok
    bounds = np.broadcast_to(np.asarray(max_pf, float), valid.shape)[valid]
    return form.with_propellant_bound(float(np.max(bounds)) if bounds.size else 1.0)


def solve(
    a: ArrayLike,
    r0: ArrayLike,
    mu: ArrayLike = MU_EARTH,
    *,
    formulation: AbstractFormulation = ArcLength(),
    solver: dfx.AbstractSolver = dfx.Dopri8(),
    rtol: float = DEFAULT_RTOL,
    atol: float = DEFAULT_ATOL,
    accuracy: float | None = None,
    controller: dfx.AbstractStepSizeController | None = None,
    max_steps: int = DEFAULT_MAX_STEPS,
    throw: bool | None = None,
    bucket_size: int | None = None,
    engine: str | AbstractEngine = "auto",
    devices: Sequence[jax.Device] | None = None,
    progress: bool = False,
    exhaust_velocity: ArrayLike = math.inf,
    v_inf: ArrayLike = 0.0,
    eccentricity: ArrayLike = 0.0,
    true_anomaly: ArrayLike = 0.0,
    max_propellant_fraction: ArrayLike = 1.0,
    steering: AbstractSteering | None = None,
    throttle: AbstractThrottle | None = None,
    c3: ArrayLike | None = None,
) -> EscapeResult:
    """Escape conditions of the tangential-thrust spiral from a circular orbit.

    A spacecraft on a circular orbit of radius `r0` about a body of gravitational
    parameter `mu` thrusts with constant acceleration `a` along its velocity until its
    specific energy reaches zero. The dimensionless problem depends on
    $\\varepsilon = a r_0^2/\\mu$ alone; it is integrated once per distinct `eps` and
    rescaled to SI.

    **Arguments:**

    - `a`: thrust acceleration, m/s^2. Scalar or array.
    - `r0`: radius of the initial circular orbit, m. Broadcastable against `a`.
    - `mu`: gravitational parameter, m^3/s^2 (default: Earth's). See `BODIES`.
    - `formulation`: `ArcLength()` (the seed's system, default) or `Cartesian()`.
    - `solver`: a diffrax solver (default `diffrax.Dopri8()`; `escape_jax.Vern9()` is
      Verner's 9(8) pair, about 5x more accurate at a given tolerance but slower at
      matched accuracy here).
    - `rtol`, `atol`: tolerances of the default PID controller (dimensionless state).
    - `accuracy`: ask for a relative accuracy of every output instead of a tolerance
      (e.g. `1e-9`): each trajectory gets the tolerance that its revolutions need
      (`tolerance_for_accuracy`; tighter at small eps, looser at large eps; with the
      parameters below, `escape_jax._physics.estimates.tolerance_for_accuracy_general`,
      which also tightens with the eccentricity). For the fast engine with Dopri8; not with
      `rtol`/`atol`.
    - `controller`: a diffrax step-size controller; overrides `rtol`/`atol`.
    - `max_steps`: the step budget per trajectory. A request whose estimated step count
      (about 16 per revolution, and revolutions grow like `1/(8 pi eps)`) exceeds it is
      refused; an integration that hits it is discarded.
    - `throw`: `True` raises on any invalid input or failed element; `False` reports a
      per-element `status` instead; `None` (default) raises for scalar input only.
    - `bucket_size`: trajectories per compiled batch and device, sorted by eps
      (default: 128 on CPU, 4096 on GPU).
    - `engine`: `"diffrax"` runs `diffrax.diffeqsolve` (the integrator of record);
      `"fast"` runs a lean batched stepper with the solver's tableau and diffrax's error
      control, several times faster on batches, for the arc-length system with
      `Dopri8` or `Vern9` and the PID controller; `"multirev"` the multi-revolution
      engine (macro steps of many revolutions while the local thrust ratio
      `eps r^2` is below 1e-4, then the fast stepper: its cost grows like `ln(1/eps)`
      instead of `1/eps`, and it gives exactly the fast engine's results for
      `eps >= 5e-5`, where it takes no macro step); `"auto"` (default) picks
      `"multirev"` when the settings allow the fast stepper and `"diffrax"`
      otherwise; or an `AbstractEngine` of one's own.
    - `progress`: show a progress bar (tqdm) over the distinct eps as their buckets
      finish; for large batches solved eagerly (not under `jax.jit`).
    - `devices`: the local JAX devices to spread buckets over (default: all of the
      default backend's, e.g. every host CPU device made with
      `--xla_force_host_platform_device_count`, or the GPUs). Under `jax.distributed`
      with several processes, every process must call `solve` with the same inputs:
      the buckets are split between processes and the results gathered.

    - `exhaust_velocity`: the engine's exhaust velocity `c`, m/s (default inf: constant
      acceleration). With a finite `c` the mass falls as `m/m0 = 1 - a t/c` and the
      acceleration `a/(m/m0)` rises; `a` is then the initial `T/m0`.
    - `v_inf`: the target hyperbolic excess speed, m/s (default 0: zero energy).
    - `eccentricity`, `true_anomaly`: the initial orbit, an ellipse with `r0` the radius
      at the start point and `true_anomaly` (rad) its true anomaly there (default 0, 0:
      the circular orbit of radius `r0`). An unbound start (eccentricity 1 or more) is
      solved when its specific energy is below the target `v_inf^2/2`, and gives
      `Status.no_escape_needed` at or above it; a true anomaly at or beyond a
      hyperbola's asymptote (`1 + e cos(true_anomaly) <= 0`) is invalid input.
    - `max_propellant_fraction`: the largest fraction of the initial mass that may be
      spent (default 1); beyond it, `Status.propellant_exhausted`.
    - `steering`: how the thrust is pointed: `Tangential()` (default, along the
      velocity), `Circumferential()`, `Radial()`, `FixedAngle(alpha)` or a law of one's
      own (`AbstractSteering`); its parameters broadcast with `a` and `r0` and are
      differentiable. A law whose energy rises (`energy_rises`) runs on the fast
      engine's energy system; the others (`Radial()`) on the diffrax engine in time
      (`Cartesian()`). Where a law cannot reach the target (radial thrust below eps =
      1/8 at constant acceleration, a fixed angle of 90 degrees or more): `Status.no_escape`.
    - `c3`: the target as a characteristic energy `C3 = v_inf^2`, m^2/s^2, instead of
      `v_inf` (e.g. `1e6` for 1 km^2/s^2); a negative C3 is refused (an invalid
      element in a batch). An initial orbit by its perigee and apogee: `Orbit`,
      unpacked (`solve(a, **ej.Orbit(perigee=6678e3, apogee=42164e3))`).

    All five broadcast with `a` and `r0`. Those at their default everywhere are
    inactive: with none given, the seed's case runs (the arc-length system, bit for bit
    as without them); otherwise the energy formulation does (`ArcLength()` stands for
    `Energy()` there), over the active parameters alone. The engines are the same:
    `"fast"` (the lean batched stepper, Dopri8 or Vern9, no controller of one's own),
    `"multirev"` (the same with macro steps for circular starts below eps = 5e-5, and
    for eccentric starts where they are cheaper: from GTO below eps of about 1e-5) and
    `"diffrax"`. Away from the seed's case, at the default `rtol`/`atol` the fast
    engines give each trajectory the tolerance of `tolerance_for_accuracy_general` for
    a relative accuracy of 1e-9, never looser than 1e-13 (tighter from eccentric orbits
    at small eps); the diffrax engine runs at rtol = atol = 1e-13 as given.

    xarray DataArrays among the inputs broadcast against each other by dimension name
    (`xarray.broadcast`, the dimensions in their order of first appearance: `a` along
    `"a"` and `r0` along `"r0"` give an `(a, r0)` grid), and must carry the same
    coordinates along the dimensions they share; other arrays broadcast by position.

    **Returns:** an `EscapeResult` of the broadcast shape of the inputs.

    Differentiable with `jax.grad`, `jax.jvp`, `jax.jacfwd` with respect to `a`, `r0`
    and `mu` (forward sensitivities through the integrator).
    """
    v_inf = v_inf_of_c3(v_inf, c3, throw=throw)
    others = {
        "exhaust_velocity": exhaust_velocity,
        "v_inf": v_inf,
        "eccentricity": eccentricity,
        "true_anomaly": true_anomaly,
        "max_propellant_fraction": max_propellant_fraction,
    }
    a, r0, mu, given, input_code = all_inputs(
        a, r0, mu, others, throw=throw, tangential=is_tangential(steering)
    )
    laws, a, r0, mu, given, input_code = law_inputs(
        {"steering": steering, "throttle": throttle}, a, r0, mu, given, input_code, throw=throw
    )
    bad = input_code != Status.ok
    raise_now = throw if throw is not None else a.shape == ()
    max_steps = _check_settings(rtol, atol, max_steps)
    if devices is None:
        devices = jax.local_devices()
    elif not len(devices):
        raise ValueError(
            "devices must hold at least one JAX device (see jax.local_devices()), "
            f"got devices={devices!r}"
        )
    if bucket_size is None:
        bucket_size = DEFAULT_BUCKET_SIZE.get(devices[0].platform, 1024)
    bucket_size = positive_integer("bucket_size", bucket_size)
    max_pf = given.pop("max_propellant_fraction", None)

    problem = _problem(a, r0, mu, given, laws)
    form = _propellant_bound(formulation.for_problem(problem), max_pf, input_code)
    run = _engine(engine, problem, form, solver, controller, rtol, atol, max_steps, accuracy)
    over, work = _prepare(problem, bad, run, max_steps)
    concrete = not isinstance(work, jax.core.Tracer)
    if concrete and raise_now and bool(over.any()):
        raise ValueError(_budget_message(problem, int(jnp.argmax(over)), run, max_steps))
    if problem.is_seed:

        def key_of(eps):  # steps grow like 1/eps
            return eps

    else:

        def key_of(rows):
            return _sort_key(run, rows, problem.layout)

    out = dimensionless(work, OnRows(run, problem.layout), bucket_size, devices, key_of, progress)

    status = _status(out, bad, input_code, over, 1.0 if max_pf is None else max_pf)
    ok = status == Status.ok
    if raise_now and concrete and not bool(ok.all()):
        flat_status = np.asarray(status).reshape(-1)
        i = int(np.argmax(flat_status != Status.ok))
        raise EscapeSolveError(
            _failure_message(problem, i, Status(int(flat_status[i])), formulation, max_steps)
        )
    # Constant acceleration, the engine always on: the delta-v is `a t` exactly.
    constant = problem.kappa is None and problem.throttle is None
    inputs = (*given.values(), *(() if max_pf is None else (max_pf,)), *jax.tree.leaves(laws))
    result = _assemble(out, a, r0, mu, bad, over, status, inputs, constant)
    if raise_now and not concrete:
        # Under jit the status is known only at run time; the error names it. It guards
        # the returned arrays themselves, so that XLA cannot drop the check where it
        # finds the outputs constant (an input known invalid when compiling).
        first = jnp.argmax(~ok.reshape(-1))
        messages = [f"escape_jax.solve: no result for an element: {s.message}" for s in Status]
        result = eqx.branched_error_if(result, ~ok.all(), status.reshape(-1)[first], messages)
    return result


def estimated_cost(a: ArrayLike, r0: ArrayLike, mu: ArrayLike = MU_EARTH, **options) -> np.ndarray:
    """The integrator steps each element of `solve(a, r0, mu, **options)` is expected to
    take, by the estimate of the engine that solve would run (0 for invalid elements).

    For weighting progress and sharing work out: the multi-revolution engine's cost
    barely grows with the revolutions, the others' like `1/eps`. Options that only
    schedule the work (`bucket_size`, `devices`, `progress`, `throw`) are ignored.
    """
    get = options.get
    others = {n: get(n, default) for n, default in ORBIT_DEFAULTS.items()}
    tangential = is_tangential(get("steering"))
    a, r0, mu, given, code = all_inputs(a, r0, mu, others, throw=False, tangential=tangential)
    laws = {"steering": get("steering"), "throttle": get("throttle")}
    laws, a, r0, mu, given, code = law_inputs(laws, a, r0, mu, given, code, throw=False)
    given.pop("max_propellant_fraction", None)
    problem = _problem(a, r0, mu, given, laws)
    run = _engine(
        get("engine", "auto"),
        problem,
        get("formulation", ArcLength()),
        get("solver", dfx.Dopri8()),
        get("controller"),
        get("rtol", DEFAULT_RTOL),
        get("atol", DEFAULT_ATOL),
        positive_integer("max_steps", get("max_steps", DEFAULT_MAX_STEPS)),
        get("accuracy"),
    )
    steps = np.asarray(_estimated_steps(run, problem), float).reshape(a.shape)
    return np.where(np.asarray(code) == Status.ok, steps, 0.0)
