"""The generalised escape spiral: mass flow, a target excess speed, elliptic starts.

Dimensionless as in `_model` (`mu = 1`, lengths in units of the START radius `r0`,
speeds of `v0 = sqrt(mu/r0)`), with five parameters per trajectory, one row of `P`:

- `eps = a r0^2/mu`, the initial thrust acceleration `T/m0` over local gravity;
- `kappa = v0/c`, `c` the exhaust velocity (`kappa = 0`: constant acceleration);
- `lam = v_inf/v0`, the target hyperbolic excess speed (target energy `lam^2/2`);
- `e0`, the eccentricity of the initial orbit (`0 <= e0 < 1`);
- `nu0`, its true anomaly at the start point, rad.

Thrust is along the velocity with `a(t) = eps/(1 - eps kappa t)` (mass
`m/m0 = 1 - eps kappa t`). Two independent formulations:

- `Energy`: the specific energy `E = v^2/2 - 1/r` rises monotonically (`dE/dt = a v`),
  so it replaces time as the independent variable on the fixed interval `[E0, E1]`,
  normalised to `sigma in [0, 1]`. The characteristic velocity `w` is a state
  (`dw/dE = 1/v`), and the rocket equation gives `a = eps exp(kappa w)`: the same
  acceleration as `eps/(1 - eps kappa t)` (both say `m/m0 = exp(-kappa w) = 1 - eps kappa
  t`), but with no singularity to approach. The time is a quadrature `dt/dE = 1/(a v)`.
- `CartesianGeneral`: Newton's equations in time with `a = eps/(1 - eps kappa t)`, an
  event at the target energy; delta-v and propellant from `t`. Shares no algebra with
  `Energy` beyond the initial state.
"""

import abc
import math
from collections.abc import Sequence
from typing import ClassVar

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jaxtyping import Array, ArrayLike, Float, Scalar

from . import _x64  # noqa: F401 (switches JAX to 64-bit floats; see _x64)
from ._defaults import DEFAULT_ATOL, DEFAULT_MAX_STEPS, DEFAULT_RTOL
from ._result import EscapeResult, Status


PARAMS = ("eps", "kappa", "lam", "e0", "nu0")
"""The columns of the parameter matrix `P[n, 5]`."""

COLUMNS = (
    "path",
    "radius",
    "time",
    "delta_v",
    "revolutions",
    "flight_path_angle",
    "propellant_fraction",
    "num_steps",
    "code",
)
"""Columns of the general kernel's output: dimensionless results, then bookkeeping."""

_COL = {name: i for i, name in enumerate(COLUMNS)}
_WIDTH = len(COLUMNS)
_NP = len(PARAMS)

CODE_OK = float(Status.ok)
CODE_MAX_STEPS = float(Status.max_steps_reached)
CODE_FAILED = float(Status.solver_failed)
CODE_NO_ESCAPE = float(Status.no_escape)
CODE_PROPELLANT = float(Status.propellant_exhausted)

# Bound on the characteristic velocity (units of v0) of the Cartesian run when no
# propellant bound comes first: from any bound orbit to lam <= a few, low thrust needs
# about 1 + lam (1 to reach zero energy, then lam), well below this.
_DV_BOUND = 6.0


def initial_energy(e0, nu0):
    """`(E0, gamma0)`: energy and flight-path angle at `r = 1` on the initial orbit."""
    p = 1.0 + e0 * jnp.cos(nu0)  # the semi-latus rectum in units of the start radius
    return -(1.0 - e0 * e0) / (2.0 * p), jnp.arctan2(e0 * jnp.sin(nu0), p)


def _unpack(p):
    eps, kappa, lam, e0, nu0 = (p[i] for i in range(_NP))
    energy0, gamma0 = initial_energy(e0, nu0)
    return eps, kappa, lam, energy0, gamma0


def _code(result: dfx.RESULTS) -> Scalar:
    return jnp.where(
        (result == dfx.RESULTS.successful) | (result == dfx.RESULTS.event_occurred),
        CODE_OK,
        jnp.where(result == dfx.RESULTS.max_steps_reached, CODE_MAX_STEPS, CODE_FAILED),
    )


def _pack(path, radius, time, delta_v, theta, gamma, propellant, num_steps, code):
    return jnp.stack(
        [
            path,
            radius,
            time,
            delta_v,
            theta / (2.0 * jnp.pi),
            gamma,
            propellant,
            jnp.asarray(num_steps).astype(jnp.float64),
            code,
        ]
    )


class AbstractGeneralFormulation(eqx.Module):
    """A way of integrating one trajectory of the generalised problem."""

    steps_per_revolution: eqx.AbstractClassVar[float]

    @abc.abstractmethod
    def integrate(self, p, solver, controller, max_steps) -> dfx.Solution:
        """The diffrax solution of one dimensionless trajectory, `p` a row of `P`."""

    @abc.abstractmethod
    def outputs(self, p, sol: dfx.Solution) -> Float[Array, " 9"]:
        """Dimensionless results in the order of `COLUMNS`."""

    def solve_one(self, p, solver, controller, max_steps) -> Float[Array, " 9"]:
        return self.outputs(p, self.integrate(p, solver, controller, max_steps))


def energy_vector_field(sigma, state, args):
    """The system in `sigma = (E - E0)/(E1 - E0)`; `state = (r, theta, gamma, w, t, s)`."""
    eps, kappa, energy0, span = args
    r, _, gamma, w, _, _ = state
    energy = energy0 + span * sigma
    inv_r = 1.0 / r
    v2 = 2.0 * (energy + inv_r)
    inv_v = jax.lax.rsqrt(v2)
    inv_a = jnp.exp(-kappa * w) / eps  # 1/a = m/(eps m0) = exp(-kappa w)/eps
    cos_g = jnp.cos(gamma)
    return span * jnp.stack(
        [
            jnp.sin(gamma) * inv_a,
            cos_g * inv_a * inv_r,
            inv_r * (1.0 - inv_r / v2) * cos_g * inv_a,
            inv_v,
            inv_a * inv_v,
            inv_a,
        ]
    )


class Energy(AbstractGeneralFormulation):
    """Energy as the independent variable, from `E0` to `E1 = lam^2/2`."""

    # Measured with Dopri8 at rtol = atol = 1e-13 (tests/test_general.py checks the
    # budget estimate against the step counts over a sample of the parameter space).
    steps_per_revolution = 16.0

    def integrate(self, p, solver, controller, max_steps):
        eps, kappa, lam, energy0, gamma0 = _unpack(p)
        span = 0.5 * lam * lam - energy0
        return dfx.diffeqsolve(
            dfx.ODETerm(energy_vector_field),
            solver,
            t0=0.0,
            t1=1.0,
            dt0=None,
            y0=jnp.stack([1.0, 0.0, gamma0, 0.0, 0.0, 0.0]),
            args=(eps, kappa, energy0, span),
            saveat=dfx.SaveAt(t1=True),
            stepsize_controller=controller,
            max_steps=max_steps,
            adjoint=dfx.ForwardMode(),
            throw=False,
        )

    def outputs(self, p, sol):
        kappa = p[1]
        r, theta, gamma, w, t, s = sol.ys[-1]
        propellant = -jnp.expm1(-kappa * w)
        code = _code(sol.result)
        code = jnp.where((code == CODE_OK) & ~(propellant < 1.0), CODE_PROPELLANT, code)
        return _pack(s, r, t, w, theta, gamma, propellant, sol.stats["num_steps"], code)


def cartesian_general_vector_field(t, state, args):
    """Planar two-body motion with `a = eps/(1 - eps kappa t)` along the velocity.

    `state = (x, y, vx, vy, s, theta)`.
    """
    eps, kappa, _ = args
    x, y, vx, vy, _, _ = state
    r2 = x * x + y * y
    r = jnp.sqrt(r2)
    v = jnp.sqrt(vx * vx + vy * vy)
    k = -1.0 / (r2 * r)
    acc = eps / (1.0 - eps * kappa * t)
    return jnp.stack(
        [vx, vy, k * x + acc * vx / v, k * y + acc * vy / v, v, (x * vy - y * vx) / r2]
    )


def _energy_above_target(t, y, args, **kwargs):
    x, y, vx, vy, _, _ = y
    return 0.5 * (vx * vx + vy * vy) - 1.0 / jnp.sqrt(x * x + y * y) - args[2]


class CartesianGeneral(AbstractGeneralFormulation):
    """Time-domain Cartesian integration, stopped by an event at the target energy.

    The time bound is where the characteristic velocity reaches `_DV_BOUND` or the
    propellant fraction `max_propellant_fraction` (before the mass runs out at
    `t = 1/(eps kappa)`); no event by then gives `Status.propellant_exhausted` if the
    propellant bound came first, else `Status.no_escape`.
    """

    max_propellant_fraction: float = 1.0
    root_finder: optx.AbstractRootFinder = optx.Newton(rtol=1e-14, atol=1e-14)
    steps_per_revolution = 80.0

    def _bounds(self, eps, kappa):
        frac_dv = -jnp.expm1(-kappa * _DV_BOUND)
        frac = jnp.minimum(frac_dv, self.max_propellant_fraction)
        flow = eps * kappa
        t1 = jnp.where(kappa > 0, frac / jnp.where(kappa > 0, flow, 1.0), _DV_BOUND / eps)
        by_propellant = (kappa > 0) & (self.max_propellant_fraction < frac_dv)
        return t1, by_propellant

    def integrate(self, p, solver, controller, max_steps):
        eps, kappa, lam, energy0, gamma0 = _unpack(p)
        speed = jnp.sqrt(2.0 * (energy0 + 1.0))
        y0 = jnp.stack([1.0, 0.0, speed * jnp.sin(gamma0), speed * jnp.cos(gamma0), 0.0, 0.0])
        t1, _ = self._bounds(eps, kappa)
        return dfx.diffeqsolve(
            dfx.ODETerm(cartesian_general_vector_field),
            solver,
            t0=0.0,
            t1=t1,
            dt0=None,
            y0=y0,
            args=(eps, kappa, 0.5 * lam * lam),
            saveat=dfx.SaveAt(t1=True),
            stepsize_controller=controller,
            event=dfx.Event(_energy_above_target, self.root_finder, direction=True),
            max_steps=max_steps,
            adjoint=dfx.ForwardMode(),
            throw=False,
        )

    def outputs(self, p, sol):
        eps, kappa = p[0], p[1]
        x, y, vx, vy, path, theta = sol.ys[-1]
        t = sol.ts[-1]
        r = jnp.sqrt(x * x + y * y)
        v = jnp.sqrt(vx * vx + vy * vy)
        propellant = eps * kappa * t
        safe = jnp.where(kappa > 0, kappa, 1.0)
        delta_v = jnp.where(kappa > 0, -jnp.log1p(-propellant) / safe, eps * t)
        _, by_propellant = self._bounds(eps, kappa)
        code = _code(sol.result)
        missed = (code == CODE_OK) & ~sol.event_mask
        code = jnp.where(missed, jnp.where(by_propellant, CODE_PROPELLANT, CODE_NO_ESCAPE), code)
        gamma = jnp.arcsin((x * vx + y * vy) / (r * v))
        return _pack(path, r, t, delta_v, theta, gamma, propellant, sol.stats["num_steps"], code)


# --- cost estimate --------------------------------------------------------------------

# Steps per revolution grow with the eccentricity of the initial orbit (the periapsis
# passes are short and fast); measured with Energy and Dopri8 at rtol = atol = 1e-13
# and bounded in tests/test_general.py.
ECCENTRIC_STEPS = 4.0


def estimated_revolutions_general(eps, kappa, lam, e0, nu0) -> Array:
    """Revolutions to the target, a conservative estimate.

    A near-circular spiral under constant acceleration gains energy `eps v` per unit
    time and turns at `r^{-3/2}`, so `dtheta/dE = 1/(eps r) = -2E/eps` and the
    revolutions from `E0` to zero energy are `E0^2/(2 pi eps)` (`1/(8 pi eps)` from a
    circle). Mass flow only raises the acceleration, so it only shortens the spiral;
    the part beyond zero energy is less than a revolution (the `+ 1`).
    """
    del kappa, lam
    energy0, _ = initial_energy(jnp.asarray(e0), jnp.asarray(nu0))
    return energy0**2 / (2.0 * jnp.pi * jnp.asarray(eps)) + 1.0


def estimated_steps_general(
    eps, kappa, lam, e0, nu0, formulation: AbstractGeneralFormulation | None = None
) -> Array:
    """A conservative estimate of the integrator steps at the default tolerances."""
    per_rev = (Energy() if formulation is None else formulation).steps_per_revolution
    factor = 1.0 + ECCENTRIC_STEPS * jnp.asarray(e0) / (1.0 - jnp.minimum(jnp.asarray(e0), 0.99))
    revs = estimated_revolutions_general(eps, kappa, lam, e0, nu0)
    return per_rev * factor * revs + 200.0


# --- batched, deduplicated solve ------------------------------------------------------


class GeneralRun(eqx.Module):
    """`diffrax.diffeqsolve` vmapped over a bucket of parameter rows."""

    formulation: AbstractGeneralFormulation
    solver: dfx.AbstractSolver
    controller: dfx.AbstractStepSizeController
    max_steps: int = eqx.field(static=True)
    width: ClassVar[int] = _WIDTH

    def one(self, p: Float[Array, " 5"]) -> Float[Array, " 9"]:
        return self.formulation.solve_one(p, self.solver, self.controller, self.max_steps)

    def __call__(self, rows: Float[Array, "bucket 5"]) -> Float[Array, "bucket 9"]:
        return jax.vmap(self.one)(rows)


class WithJacobian(eqx.Module):
    """Each trajectory's outputs and their Jacobian with respect to its five parameters.

    Forward mode: five tangent solves (one per parameter, `jax.jacfwd`) alongside one
    primal, for the whole bucket. Columns: the outputs, then the Jacobian row-major
    (`width` outputs by 5 parameters).
    """

    run: GeneralRun
    width: ClassVar[int] = _WIDTH * (1 + _NP)

    def __call__(self, rows: Float[Array, "bucket 5"]) -> Float[Array, "bucket k"]:
        def both(p):
            jac, out = jax.jacfwd(lambda q: (lambda y: (y, y))(self.run.one(q)), has_aux=True)(p)
            return jnp.concatenate([out, jac.reshape(-1)])

        return jax.vmap(both)(rows)


def _solve_rows(rows, run, bucket_size, devices, cost_of):
    """Every row of `rows` through `run`, deduplicated and in buckets sorted by cost."""
    from ._schedule import run_sorted

    if isinstance(rows, jax.core.Tracer):  # jit, vmap: sort by cost, keep every row
        order = jnp.argsort(-cost_of(rows))
        return run_sorted(rows[order], run, bucket_size, devices)[jnp.argsort(order)]
    unique, inverse = np.unique(np.asarray(rows), axis=0, return_inverse=True)
    cost = np.asarray(cost_of(unique))
    order = np.argsort(-cost, kind="stable")  # the costliest first: 1/cost ascending
    out = run_sorted(unique[order], run, bucket_size, devices, key=1.0 / cost[order])
    return out[np.argsort(order)][inverse.reshape(-1)]


def dimensionless_general(
    rows: Float[Array, "n 5"], run: GeneralRun, bucket_size: int, devices
) -> Float[Array, "n 9"]:
    """The dimensionless outputs of every parameter row, with their derivative rule.

    The rule sits above the scheduler (as `_solve._dimensionless`): it computes each
    distinct trajectory's Jacobian `d(outputs)/d(params)` by forward mode and returns
    `J @ dP`, which is linear in `dP`, so JAX transposes it for `jax.grad`.
    """

    def cost_of(p):
        p = jnp.asarray(p)
        return estimated_steps_general(*(p[:, i] for i in range(_NP)), run.formulation)

    @jax.custom_jvp
    def outputs(p):
        return _solve_rows(p, run, bucket_size, devices, cost_of)

    @outputs.defjvp
    def outputs_jvp(primals, tangents):
        (p,), (dp,) = primals, tangents
        both = _solve_rows(p, WithJacobian(run), bucket_size, devices, cost_of)
        jac = both[:, _WIDTH:].reshape(-1, _WIDTH, _NP)
        return both[:, :_WIDTH], jnp.einsum("nkj,nj->nk", jac, dp)

    return outputs(rows)


# --- SI front end ---------------------------------------------------------------------


def _concrete_all(x, value) -> bool:
    if isinstance(x, jax.core.Tracer):
        return False
    try:
        return bool(np.all(np.asarray(x) == value))
    except (TypeError, ValueError):
        return False


def at_defaults(exhaust_velocity, v_inf, eccentricity, true_anomaly, max_propellant_fraction):
    """Whether every new parameter is at its default (concrete and equal everywhere)."""
    from ._inputs import as_si

    return (
        _concrete_all(as_si("exhaust_velocity", exhaust_velocity), np.inf)
        and _concrete_all(as_si("v_inf", v_inf), 0.0)
        and _concrete_all(as_si("eccentricity", eccentricity), 0.0)
        and _concrete_all(as_si("true_anomaly", true_anomaly), 0.0)
        and _concrete_all(as_si("max_propellant_fraction", max_propellant_fraction), 1.0)
    )


_CHECKS = {
    # name: (valid(x), what it must be)
    "exhaust_velocity": (lambda x: x > 0, "positive (inf for constant acceleration)"),
    "v_inf": (lambda x: (x >= 0) & (x < jnp.inf), "non-negative and finite"),
    "eccentricity": (lambda x: (x >= 0) & (x < jnp.inf), "non-negative and finite"),
    "true_anomaly": (lambda x: jnp.isfinite(x), "finite"),
    "max_propellant_fraction": (lambda x: (x > 0) & (x <= 1), "in (0, 1]"),
}


def general_inputs(a, r0, mu, exhaust_velocity, v_inf, eccentricity, true_anomaly, max_pf, throw):
    """SI arrays of one broadcast shape, and a `Status` code per element."""
    from ._inputs import _where, as_float_array, as_inputs, as_si

    a, r0, mu, code = as_inputs(a, r0, mu, throw=throw)
    values = {
        "exhaust_velocity": as_si("exhaust_velocity", exhaust_velocity),
        "v_inf": as_si("v_inf", v_inf),
        "eccentricity": as_si("eccentricity", eccentricity),
        "true_anomaly": as_si("true_anomaly", true_anomaly),
        "max_propellant_fraction": as_si("max_propellant_fraction", max_pf),
    }
    arrays = {}
    for name, v in values.items():
        arr, mask = as_float_array(name, v)
        if mask is not None:
            raise ValueError(f"{name} is a masked array; masks are supported on a, r0, mu only")
        arrays[name] = arr
    try:
        shape = jnp.broadcast_shapes(a.shape, *(x.shape for x in arrays.values()))
    except ValueError:
        shapes = ", ".join(f"{n}{tuple(x.shape)}" for n, x in arrays.items())
        raise ValueError(
            f"a, r0, mu and the thrust/orbit parameters must broadcast to one shape, got "
            f"a{tuple(a.shape)}, {shapes}"
        ) from None
    raise_now = throw if throw is not None else shape == ()
    a, r0, mu, code = (jnp.broadcast_to(x, shape) for x in (a, r0, mu, code))
    arrays = {n: jnp.broadcast_to(x, shape) for n, x in arrays.items()}
    concrete = not any(isinstance(x, jax.core.Tracer) for x in (a, *arrays.values()))
    e0 = arrays["eccentricity"]
    for name, (valid, what) in _CHECKS.items():
        bad = ~valid(arrays[name])
        if raise_now and concrete and bool(np.any(np.asarray(bad))):
            flat = np.asarray(arrays[name]).reshape(-1)
            i = int(np.argmax(np.asarray(bad).reshape(-1)))
            where = _where(name, shape, i)
            raise ValueError(f"{name} must be {what}, got {where}={flat[i].item()!r}")
        code = jnp.where((code == Status.ok) & bad, Status.invalid_input, code)
    unbound = e0 >= 1.0
    if raise_now and concrete and bool(np.any(np.asarray(unbound & (code == Status.ok)))):
        value = float(np.asarray(e0).reshape(-1)[int(np.argmax(np.asarray(unbound).reshape(-1)))])
        raise ValueError(
            f"eccentricity={value!r}: {Status.no_escape_needed.message} (the initial orbit "
            "must be an ellipse, 0 <= eccentricity < 1)"
        )
    code = jnp.where((code == Status.ok) & unbound, Status.no_escape_needed, code)
    return a, r0, mu, arrays, code


def parameters(a, r0, mu, exhaust_velocity, v_inf, eccentricity, true_anomaly):
    """The dimensionless rows `(eps, kappa, lam, e0, nu0)` of SI inputs."""
    v0 = jnp.sqrt(mu / r0)
    return jnp.stack(
        [a * r0**2 / mu, v0 / exhaust_velocity, v_inf / v0, eccentricity, true_anomaly],
        axis=-1,
    )


def general_formulation(formulation, max_propellant_fraction: float = 1.0):
    """The general formulation for `formulation` (the seed's ones map to theirs)."""
    from ._model import ArcLength, Cartesian

    if isinstance(formulation, AbstractGeneralFormulation):
        return formulation
    if isinstance(formulation, ArcLength):
        return Energy()
    if isinstance(formulation, Cartesian):
        return CartesianGeneral(max_propellant_fraction, formulation.root_finder)
    raise ValueError(
        "with exhaust_velocity, v_inf, eccentricity or true_anomaly given, formulation must "
        f"be ArcLength(), Cartesian() or a general formulation, got {formulation!r}"
    )


def solve_general(
    a: ArrayLike,
    r0: ArrayLike,
    mu: ArrayLike,
    *,
    exhaust_velocity: ArrayLike = math.inf,
    v_inf: ArrayLike = 0.0,
    eccentricity: ArrayLike = 0.0,
    true_anomaly: ArrayLike = 0.0,
    max_propellant_fraction: ArrayLike = 1.0,
    formulation=None,
    solver: dfx.AbstractSolver = dfx.Dopri8(),
    rtol: float = DEFAULT_RTOL,
    atol: float = DEFAULT_ATOL,
    controller: dfx.AbstractStepSizeController | None = None,
    max_steps: int = DEFAULT_MAX_STEPS,
    throw: bool | None = None,
    bucket_size: int | None = None,
    devices: Sequence[jax.Device] | None = None,
    prior_code: Array | None = None,
) -> EscapeResult:
    """The generalised solve in SI units; `escape_jax.solve` dispatches here.

    Validation of `rtol`, `atol`, `max_steps` and `bucket_size` is `solve`'s;
    `prior_code` is its `as_inputs` code of `a, r0, mu` (which knows masked elements).
    """
    from ._defaults import DEFAULT_BUCKET_SIZE
    from ._solve import EscapeSolveError

    a, r0, mu, arrays, input_code = general_inputs(
        a, r0, mu, exhaust_velocity, v_inf, eccentricity, true_anomaly,
        max_propellant_fraction, throw,
    )  # fmt: skip
    shape = a.shape
    if prior_code is not None:
        prior_code = jnp.broadcast_to(prior_code, shape)
        input_code = jnp.where(prior_code != Status.ok, prior_code, input_code)
    raise_now = throw if throw is not None else shape == ()
    if devices is None:
        devices = jax.local_devices()
    if bucket_size is None:
        bucket_size = DEFAULT_BUCKET_SIZE.get(devices[0].platform, 1024)
    max_pf = arrays.pop("max_propellant_fraction")
    # The Cartesian run stops at the largest propellant bound of the batch; each element
    # is then checked against its own (the fraction only grows along a trajectory).
    # Only valid elements count: one NaN bound must not spoil its neighbours' runs.
    bound = 1.0
    if not isinstance(max_pf, jax.core.Tracer) and not isinstance(input_code, jax.core.Tracer):
        valid = np.broadcast_to(np.asarray(input_code) == Status.ok, shape)
        bounds = np.broadcast_to(np.asarray(max_pf, float), shape)[valid]
        bound = float(np.max(bounds)) if bounds.size else 1.0
    form = general_formulation(Energy() if formulation is None else formulation, bound)
    if controller is None:
        controller = dfx.PIDController(rtol=rtol, atol=atol)
    run = GeneralRun(form, solver, controller, max_steps)

    bad = (input_code != Status.ok).reshape(-1)
    rows = parameters(a, r0, mu, *arrays.values()).reshape(-1, _NP)
    steps = estimated_steps_general(*(rows[:, i] for i in range(_NP)), form)
    over = jnp.where(bad, False, steps > max_steps)
    skip = bad | over
    dummy = jnp.array([1.0, 0.0, 0.0, 0.0, 0.0])
    work = jnp.where(skip[:, None], dummy, rows)
    concrete = not isinstance(work, jax.core.Tracer)
    if concrete and raise_now and bool(over.any()):
        i = int(jnp.argmax(over))
        raise ValueError(
            f"the parameters (eps, kappa, lam, e0, nu0) = {tuple(np.asarray(rows[i]).tolist())} "
            f"need about {float(steps[i]):,.0f} integrator steps, over the step budget "
            f"max_steps={max_steps:,}; pass max_steps={2 ** math.ceil(math.log2(steps[i])):,}"
        )
    out = dimensionless_general(work, run, bucket_size, devices)

    code = out[:, _COL["code"]].astype(jnp.int32)
    propellant = out[:, _COL["propellant_fraction"]]
    code = jnp.where(
        (code == Status.ok) & (propellant > max_pf.reshape(-1)), Status.propellant_exhausted, code
    )
    status = jnp.where(bad, input_code.reshape(-1), code)
    status = jnp.where(over, Status.budget_exceeded, status).reshape(shape)
    ok = status == Status.ok
    if raise_now:
        if concrete and not bool(ok.all()):
            flat = np.asarray(status).reshape(-1)
            i = int(np.argmax(flat != Status.ok))
            raise EscapeSolveError(
                f"no result for (eps, kappa, lam, e0, nu0) = "
                f"{tuple(np.asarray(rows[i]).tolist())}: {Status(int(flat[i])).message}"
            )
        elif not concrete:
            out = eqx.error_if(out, ~ok.all(), "escape_jax.solve: an element failed")

    def col(name):
        return jnp.where(ok, out[:, _COL[name]].reshape(shape), jnp.nan)

    v0 = jnp.sqrt(mu / r0)
    return EscapeResult(
        eps=jnp.where(input_code != Status.ok, jnp.nan, a * r0**2 / mu),
        path=col("path") * r0,
        radius=col("radius") * r0,
        time=col("time") * r0 / v0,
        delta_v=col("delta_v") * v0,
        revolutions=col("revolutions"),
        flight_path_angle=col("flight_path_angle"),
        status=status.astype(jnp.int32),
        num_steps=out[:, _COL["num_steps"]].reshape(shape).astype(jnp.int32),
        propellant_fraction=col("propellant_fraction"),
    )


def seed_case(a, r0, mu, code, exhaust_velocity, v_inf, eccentricity, true_anomaly):
    """`a, r0, mu, code` broadcast with the new parameters, and where they are the seed's.

    The closed forms (Battin's, the corrected ones) describe constant acceleration from
    a circular orbit to zero energy only: elsewhere they are not applicable. The true
    anomaly does not matter on a circle.
    """
    from ._inputs import as_float_array, as_si

    names = ("exhaust_velocity", "v_inf", "eccentricity", "true_anomaly")
    values = (exhaust_velocity, v_inf, eccentricity, true_anomaly)
    c, v, e, _ = (as_float_array(n, as_si(n, x))[0] for n, x in zip(names, values))
    seed = (c == jnp.inf) & (v == 0.0) & (e == 0.0)
    shape = jnp.broadcast_shapes(a.shape, seed.shape)
    a, r0, mu, code, seed = (jnp.broadcast_to(x, shape) for x in (a, r0, mu, code, seed))
    return a, r0, mu, code, seed
