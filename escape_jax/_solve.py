"""`solve`: validation, eps, scheduling of batches, the diffrax call, rescaling to SI."""

import abc
import math
from collections.abc import Sequence
from typing import ClassVar

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from ._core import x64 as _x64  # noqa: F401 (switches JAX to 64-bit floats; see _x64)
from ._core.bodies import MU_EARTH
from ._core.defaults import (
    DEFAULT_ATOL as DEFAULT_ATOL,
    DEFAULT_BUCKET_SIZE as DEFAULT_BUCKET_SIZE,
    DEFAULT_MAX_STEPS as DEFAULT_MAX_STEPS,
    DEFAULT_RTOL as DEFAULT_RTOL,
    MIN_TOL as MIN_TOL,
)
from ._core.inputs import as_inputs, eps_of
from ._core.result import EscapeResult, Status
from ._engines.multirev import (
    DEFAULT_MACRO_TOL,
    estimated_steps_multirev,
    MACRO_BELOW,
    multirev_solve,
)
from ._engines.rk import fast_solve
from ._engines.schedule import run_sorted
from ._io.progress import progress_bar
from ._physics.general import at_defaults, solve_general
from ._physics.seed import AbstractFormulation, ArcLength, COLUMNS
from ._physics.tableaus import Vern9


_COL = {name: i for i, name in enumerate(COLUMNS)}


class EscapeSolveError(RuntimeError):
    """An integration did not reach escape; no result is returned for it."""


def estimated_revolutions(eps: ArrayLike) -> Array:
    """Revolutions to escape, from the exact solution's asymptote `1/(8 pi eps)`."""
    return 1.0 / (8.0 * jnp.pi * jnp.asarray(eps)) + 1.0


def estimated_steps(eps: ArrayLike, formulation: AbstractFormulation = ArcLength()) -> Array:
    """A conservative estimate of the integrator steps at the default tolerances."""
    return formulation.steps_per_revolution * estimated_revolutions(eps) + 100.0


class AbstractEngine(eqx.Module):
    """How a bucket of dimensionless trajectories is integrated: the engine interface.

    An engine is an equinox Module (a pytree, so it passes through `jax.jit`) with

    - `width`, a class variable: the number of columns it returns per trajectory;
    - `__call__(eps)`: for a 1-D array of eps (one bucket, already sorted and padded by
      the scheduler), a `[len(eps), width]` array whose rows are the dimensionless
      results in the order of `escape_jax._physics.seed.COLUMNS` (path, radius, time,
      revolutions, flight-path angle, steps taken, status code). It must be a pure JAX
      function of `eps`, differentiable in forward mode (`jax.jvp`): `solve` puts one
      derivative rule above the scheduler that calls the engine on the tangent too.

    `solve(..., engine=...)` takes `"auto"`, `"multirev"`, `"fast"`, `"diffrax"` or an
    instance of a subclass (an engine of one's own). `estimated_steps` may be overridden
    to say what the engine's step budget check should expect. `fusable` says whether
    its buckets may be compiled with XLA:CPU's multi-output fusion
    (`escape_jax._core.config.fused_compilation`); only the engines written for it are.
    """

    width: eqx.AbstractClassVar[int]
    fusable: ClassVar[bool] = False

    @abc.abstractmethod
    def __call__(self, eps: Float[Array, " bucket"]) -> Float[Array, "bucket width"]:
        """The dimensionless results of a bucket of eps, a row per trajectory."""

    def estimated_steps(self, eps: ArrayLike, formulation: AbstractFormulation) -> Array:
        """The steps a trajectory of `eps` is expected to take (checked against
        `max_steps` before solving); by default the formulation's estimate. Written in
        `jax.numpy`: `solve` traces it inside a compiled function."""
        return estimated_steps(eps, formulation)

    def for_group(self, eps: np.ndarray) -> "AbstractEngine":
        """The engine to run a group of concrete, sorted `eps` with (the scheduler asks
        before each group); by default itself."""
        return self


class _DiffraxRun(AbstractEngine):
    """The integrator of record: `diffrax.diffeqsolve` vmapped over a bucket."""

    formulation: AbstractFormulation
    solver: dfx.AbstractSolver
    controller: dfx.AbstractStepSizeController
    max_steps: int = eqx.field(static=True)
    width: ClassVar[int] = len(COLUMNS)

    def __call__(self, eps: Float[Array, " bucket"]) -> Float[Array, "bucket 7"]:
        return jax.vmap(
            lambda e: self.formulation.solve_one(e, self.solver, self.controller, self.max_steps)
        )(eps)


def tolerance_for_accuracy(eps: ArrayLike, accuracy: float, revolutions=None) -> Array:
    """The tolerance (rtol = atol) at which a trajectory of `eps` meets `accuracy`.

    The global error of the fast engine grows with the revolutions flown. Calibrated
    against solves at rtol = atol = 1e-15 over eps from 1e-5 to 1e3 (the worst relative
    error of path, radius, time, delta-v and revolutions, and the absolute error of the
    flight-path angle), the error is below `tol * (0.5 (1 + N) + eps / 1000)` with
    `N = 1/(8 pi eps)` the revolutions (measured: about `0.075 N` at eps = 1e-5, `0.2 N`
    near eps = 1e-3; the `eps / 1000` term covers the large-thrust end, where the tiny
    angle and revolution count lose relative digits). The worst error over that range
    came out at 0.43-0.52 of the accuracy asked for, from 1e-10 to 1e-6. The tolerance
    is clipped to [1e-15, 1e-6], so below eps of about 1e-8 the accuracy is what
    float64 and 1e-15 allow.

    `revolutions` (default `1/(8 pi eps)`, from the start) are those the integration
    flies: the multi-revolution engine integrates directly only the last few hundred.
    """
    eps = jnp.asarray(eps)
    if revolutions is None:
        revolutions = 1.0 / (8.0 * jnp.pi * eps)
    return jnp.clip(accuracy / (0.5 * (1.0 + revolutions) + eps / 1000.0), 1e-15, 1e-6)


class _FastRun(AbstractEngine):
    """The lean batched stepper of `_fast.py` (arc-length system, PID on rtol/atol).

    With `accuracy` set, each trajectory gets its own tolerance from
    `tolerance_for_accuracy` instead of `rtol`/`atol`.
    """

    rtol: float = eqx.field(static=True)
    atol: float = eqx.field(static=True)
    max_steps: int = eqx.field(static=True)
    method: str = eqx.field(static=True, default="dopri8")
    accuracy: float | None = eqx.field(static=True, default=None)
    width: ClassVar[int] = len(COLUMNS)
    fusable: ClassVar[bool] = True

    def __call__(self, eps: Float[Array, " bucket"]) -> Float[Array, "bucket 7"]:
        if self.accuracy is None:
            return fast_solve(eps, self.rtol, self.atol, self.max_steps, self.method)
        tol = jax.lax.stop_gradient(tolerance_for_accuracy(eps, self.accuracy))
        return fast_solve(eps, tol, tol, self.max_steps, self.method)


class _MultirevRun(AbstractEngine):
    """The multi-revolution engine of `_multirev.py`: macro steps of many revolutions
    while `eps r^2 < HANDOVER`, then the fast stepper to escape.

    `rtol`/`atol` (or, with `accuracy`, the tolerance law on the revolutions left at the
    hand-over) govern the direct part; `macro_tol` the macro steps (`accuracy / 10`
    with `accuracy`). A trajectory with `eps >= MACRO_BELOW` (5e-5) takes no macro step and gets
    exactly the fast engine's result.
    """

    rtol: float = eqx.field(static=True)
    atol: float = eqx.field(static=True)
    max_steps: int = eqx.field(static=True)
    method: str = eqx.field(static=True, default="dopri8")
    accuracy: float | None = eqx.field(static=True, default=None)
    macro_tol: float = eqx.field(static=True, default=DEFAULT_MACRO_TOL)
    width: ClassVar[int] = len(COLUMNS)
    fusable: ClassVar[bool] = True

    def __call__(self, eps: Float[Array, " bucket"]) -> Float[Array, "bucket 7"]:
        if self.accuracy is None:
            return multirev_solve(
                eps, self.rtol, self.atol, self.max_steps, self.macro_tol, self.method
            )
        accuracy = self.accuracy

        def tol(eps, radius):  # the law on the revolutions left after the hand-over
            left = 1.0 / (8.0 * jnp.pi * eps * radius * radius)
            return jax.lax.stop_gradient(tolerance_for_accuracy(eps, accuracy, left))

        return multirev_solve(eps, tol, tol, self.max_steps, accuracy / 10.0, self.method)

    def estimated_steps(self, eps, formulation):
        return estimated_steps_multirev(eps)

    def for_group(self, eps):
        # No macro step in the group: the fast engine gives the same results, and is a
        # smaller function to trace and compile.
        return self.direct() if eps.size and eps.min() >= MACRO_BELOW else self

    def direct(self) -> _FastRun:
        """The fast engine that gives the same results where no macro step is taken."""
        return _FastRun(self.rtol, self.atol, self.max_steps, self.method, self.accuracy)


class _WithTangent(AbstractEngine):
    """An engine's outputs and their derivatives with respect to eps, side by side.

    Every output of a trajectory depends on its one scalar eps, so forward mode is the
    cheap derivative: one tangent solve alongside the primal gives d(output)/d(eps) for
    the whole bucket.
    """

    run: AbstractEngine
    width: ClassVar[int] = 2 * len(COLUMNS)

    @property
    def fusable(self) -> bool:
        return self.run.fusable

    def for_group(self, eps):
        return _WithTangent(self.run.for_group(eps))

    def __call__(self, eps: Float[Array, " bucket"]) -> Float[Array, "bucket 14"]:
        out, dout_deps = jax.jvp(self.run, (eps,), (jnp.ones_like(eps),))
        return jnp.concatenate([out, dout_deps], axis=1)


def _solve_all(work, run, bucket_size, devices, progress=False):
    """Every element of `work` through `run`, in sorted buckets."""
    if isinstance(work, jax.core.Tracer):  # jit, vmap: sort, keep every element
        order = jnp.argsort(work)
        return run_sorted(work[order], run, bucket_size, devices)[jnp.argsort(order)]
    # Concrete: each distinct eps once, and the scheduler cuts groups by eps spread. The
    # eps stay a NumPy array: under reverse mode this runs inside JAX's partial
    # evaluation, where `jnp.asarray` of a constant would hand the scheduler a tracer.
    unique, inverse = np.unique(np.asarray(work), return_inverse=True)
    desc = "solve" if run.width == len(COLUMNS) else "solve with derivatives"
    with progress_bar(progress, total=unique.size, desc=desc, unit=" eps") as bar:
        on_group = bar.update if progress else None
        out = run_sorted(unique, run, bucket_size, devices, on_group=on_group)
    return jnp.asarray(out[inverse.reshape(-1)])


def _dimensionless(work, run, bucket_size, devices, progress=False) -> Float[Array, "n 7"]:
    """The dimensionless outputs of every eps in `work`, with their derivative rule.

    The rule sits here, above the scheduler, rather than on each bucket: under `jax.jvp`
    or `jax.grad` of an eager call its primal eps are concrete, so the tangent solve is
    deduplicated and cut into buckets by eps spread just as the solve is. The rule is
    linear in the tangent, so JAX transposes it for reverse mode.
    """

    @jax.custom_jvp
    def outputs(w):
        return _solve_all(w, run, bucket_size, devices, progress)

    @outputs.defjvp
    def outputs_jvp(primals, tangents):
        (w,), (dw,) = primals, tangents
        both = _solve_all(w, _WithTangent(run), bucket_size, devices, progress)
        k = run.width
        return both[:, :k], both[:, k:] * dw[:, None]

    return outputs(work)


# The diffrax solvers the fast engine runs, and their names in `_fast.METHODS`. Dopri8
# stays the default at every tolerance: Vern9 takes up to 13% fewer steps at rtol 1e-14
# and 1e-15 but 16 field evaluations a step to Dopri8's 13, and was 1.2-1.3x slower at
# matched accuracy on the CPU (benchmarks/bench_order.py, benchmarks/README.md).
_FAST_METHODS = {dfx.Dopri8: "dopri8", Vern9: "vern9"}


ENGINES = ("auto", "multirev", "fast", "diffrax")
"""The engines `solve(..., engine=...)` takes by name."""


def _engine(engine, formulation, solver, controller, rtol, atol, max_steps) -> AbstractEngine:
    if isinstance(engine, AbstractEngine):
        return engine
    fast_ok = (
        isinstance(formulation, ArcLength) and type(solver) in _FAST_METHODS and controller is None
    )
    if engine not in ENGINES:
        raise ValueError(
            f"engine must be one of {', '.join(map(repr, ENGINES))}, got engine={engine!r}"
        )
    if engine in ("fast", "multirev") and not fast_ok:
        raise ValueError(
            f"engine={engine!r} integrates the arc-length system with Dopri8 or Vern9 and the "
            "PID controller on rtol/atol; use engine='diffrax' for formulation="
            f"{formulation!r}, solver={solver!r}, controller={controller!r}"
        )
    if engine == "fast":
        return _FastRun(float(rtol), float(atol), max_steps, _FAST_METHODS[type(solver)])
    if engine == "multirev" or (engine == "auto" and fast_ok):
        return _MultirevRun(float(rtol), float(atol), max_steps, _FAST_METHODS[type(solver)])
    if controller is None:
        controller = dfx.PIDController(rtol=rtol, atol=atol)
    return _DiffraxRun(formulation, solver, controller, max_steps)


def _with_accuracy(run, accuracy, rtol, atol) -> AbstractEngine:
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
    if not isinstance(run, (_FastRun, _MultirevRun)) or run.method != "dopri8":
        raise ValueError(
            "accuracy= is calibrated for the fast and multi-revolution engines (arc-length "
            "system, Dopri8, no controller of one's own); use rtol/atol with other settings"
        )
    return type(run)(run.rtol, run.atol, run.max_steps, run.method, float(accuracy))


def _as_float(x) -> float:
    try:
        return float(x)
    except (TypeError, ValueError):
        return math.nan


def _budget_message(eps: float, run: AbstractEngine, formulation, max_steps: int) -> str:
    revs = float(estimated_revolutions(eps))
    steps = float(run.estimated_steps(eps, formulation))
    return (
        f"eps={eps:.6g} needs about {revs:,.0f} revolutions, roughly {steps:,.0f} "
        f"integrator steps, over the step budget max_steps={max_steps:,}. Pass "
        f"max_steps={2 ** math.ceil(math.log2(steps)):,} (CLI: --max-steps) to raise it; "
        "run time grows like 1/eps."
    )


def _failure_message(eps: float, status: Status, formulation, max_steps: int) -> str:
    message = f"no result for eps={eps:.6g}: {status.message}"
    expected = float(estimated_steps(eps, formulation))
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
@eqx.filter_jit
def _prepare(a, r0, mu, bad, run, formulation, max_steps):
    eps = eps_of(a, r0, mu)
    flat_eps = eps.reshape(-1)
    over = jnp.where(bad, False, run.estimated_steps(eps, formulation) > max_steps)
    over = over.reshape(-1)
    work = jnp.where(bad.reshape(-1) | over, 1.0, flat_eps)  # solved cheaply, then discarded
    return eps, flat_eps, over, work


@jax.jit
def _status(out, bad, input_code, over):
    code = out[:, _COL["code"]].astype(jnp.int32)
    status = jnp.where(bad.reshape(-1), input_code.reshape(-1), code)
    return jnp.where(over, Status.budget_exceeded, status).reshape(bad.shape).astype(jnp.int32)


@jax.jit
def _assemble(out, a, r0, mu, eps, bad, status) -> EscapeResult:
    ok = status == Status.ok

    def col(name):
        return jnp.where(ok, out[:, _COL[name]].reshape(eps.shape), jnp.nan)

    v0 = jnp.sqrt(mu / r0)
    time = col("time") * r0 / v0
    return EscapeResult(
        eps=jnp.where(bad, jnp.nan, eps),
        path=col("path") * r0,
        radius=col("radius") * r0,
        time=time,
        delta_v=a * time,
        revolutions=col("revolutions"),
        flight_path_angle=col("flight_path_angle"),
        status=status,
        num_steps=out[:, _COL["num_steps"]].reshape(eps.shape).astype(jnp.int32),
        propellant_fraction=jnp.where(ok, 0.0, jnp.nan),
    )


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
      parameters below, `escape_jax._physics.general.tolerance_for_accuracy_general`, which
      also tightens with the eccentricity). For the fast engine with Dopri8; not with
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
      the circular orbit of radius `r0`). An eccentricity of 1 or more gives
      `Status.no_escape_needed`.
    - `max_propellant_fraction`: the largest fraction of the initial mass that may be
      spent (default 1); beyond it, `Status.propellant_exhausted`.

    All five broadcast with `a` and `r0`. When every one is at its default the seed's
    path runs (the arc-length system, bit for bit as without them); otherwise the
    generalised energy formulation (`escape_jax._physics.general`) does, with `formulation`
    `ArcLength()` mapped to `Energy()` and `Cartesian()` to `CartesianGeneral()`. Its
    engines: `"fast"` (the lean batched stepper on the Energy system, Dopri8 or Vern9,
    no controller of one's own), `"multirev"` (the same with the multi-revolution
    engine's macro steps for circular starts below eps = 5e-5; `"auto"` picks it when
    the fast stepper can run) and `"diffrax"` (the integrator of record). At the
    default `rtol`/`atol` the fast engine gives each trajectory the tolerance of
    `tolerance_for_accuracy_general` for a relative accuracy of 1e-9, never looser than
    1e-13 (tighter from eccentric orbits at small eps); the diffrax engine runs at
    rtol = atol = 1e-13 as given.

    **Returns:** an `EscapeResult` of the broadcast shape of the inputs.

    Differentiable with `jax.grad`, `jax.jvp`, `jax.jacfwd` with respect to `a`, `r0`
    and `mu` (forward sensitivities through the integrator).
    """
    a, r0, mu, input_code = as_inputs(a, r0, mu, throw=throw)
    bad = input_code != Status.ok
    raise_now = throw if throw is not None else a.shape == ()
    if not (isinstance(max_steps, int) and max_steps > 0):
        raise ValueError(f"max_steps must be a positive integer, got max_steps={max_steps!r}")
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
    if devices is None:
        devices = jax.local_devices()
    if bucket_size is None:
        bucket_size = DEFAULT_BUCKET_SIZE.get(devices[0].platform, 1024)
    if not (isinstance(bucket_size, int) and bucket_size > 0):
        raise ValueError(f"bucket_size must be a positive integer, got bucket_size={bucket_size!r}")
    if not at_defaults(
        exhaust_velocity, v_inf, eccentricity, true_anomaly, max_propellant_fraction
    ):
        if isinstance(engine, AbstractEngine) or engine not in ENGINES:
            raise ValueError(
                "with exhaust_velocity, v_inf, eccentricity or true_anomaly the engine is "
                "the energy formulation's own: use engine='auto', 'multirev', 'fast' or "
                f"'diffrax', got engine={engine!r}"
            )
        if progress:
            raise ValueError(
                "progress= shows the seed's case only; solve without it when giving "
                "exhaust_velocity, v_inf, eccentricity or true_anomaly"
            )
        return solve_general(
            a, r0, mu, exhaust_velocity=exhaust_velocity, v_inf=v_inf,
            eccentricity=eccentricity, true_anomaly=true_anomaly,
            max_propellant_fraction=max_propellant_fraction, formulation=formulation,
            solver=solver, rtol=rtol, atol=atol, controller=controller,
            max_steps=max_steps, throw=throw, bucket_size=bucket_size, devices=devices,
            prior_code=input_code, engine=engine, accuracy=accuracy,
        )  # fmt: skip
    run = _engine(engine, formulation, solver, controller, rtol, atol, max_steps)
    if accuracy is not None:
        run = _with_accuracy(run, accuracy, rtol, atol)

    eps, flat_eps, over, work = _prepare(a, r0, mu, bad, run, formulation, max_steps)
    concrete = not isinstance(work, jax.core.Tracer)
    if concrete and raise_now and bool(over.any()):
        first = float(flat_eps[jnp.argmax(over)])
        raise ValueError(_budget_message(first, run, formulation, max_steps))
    out = _dimensionless(work, run, bucket_size, devices, progress)

    status = _status(out, bad, input_code, over)
    ok = status == Status.ok
    if raise_now and concrete and not bool(ok.all()):
        flat_status = np.asarray(status).reshape(-1)
        i = int(np.argmax(flat_status != Status.ok))
        raise EscapeSolveError(
            _failure_message(
                float(flat_eps[i]), Status(int(flat_status[i])), formulation, max_steps
            )
        )
    result = _assemble(out, a, r0, mu, eps, bad, status)
    if raise_now and not concrete:
        # Under jit the status is known only at run time; the error names it. It guards
        # the returned arrays themselves, so that XLA cannot drop the check where it
        # finds the outputs constant (an input known invalid when compiling).
        first = jnp.argmax(~ok.reshape(-1))
        messages = [f"escape_jax.solve: no result for an element: {s.message}" for s in Status]
        result = eqx.branched_error_if(result, ~ok.all(), status.reshape(-1)[first], messages)
    return result
