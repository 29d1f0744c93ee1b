"""Derivatives through the solver against Richardson-extrapolated central differences.

The outputs carry a ripple with period about one revolution, `d eps ~ 8 pi eps^2`
(docs/physics.md, The ripple): the difference steps are a small fraction of it, and the solves
are tight (rtol = atol = 1e-14) so that rounding in the differences stays far below the
tolerance checked.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import escape_jax as ej


EPS = np.array([1e-4, 1e-3, 1e-2, 0.1])
TIGHT = {"rtol": 1e-14, "atol": 1e-14}
NAMES = ("delta_v", "radius", "revolutions")


def outputs(eps):
    r = ej.solve(eps, 1.0, 1.0, **TIGHT)
    return jnp.stack([getattr(r, q) for q in NAMES])


def richardson(eps):
    # Central differences at h, h/2, h/4 with two Richardson levels (error O(h^6)), all
    # in one batched solve; h is 1/16 of the ripple period.
    period = 8 * np.pi * eps**2
    h = np.minimum(period / 16, eps * 1e-3)
    steps = [h, h / 2, h / 4]
    shifted = np.concatenate([eps + s * k for k in steps for s in (-1, 1)])
    f = np.asarray(outputs(shifted)).reshape(len(NAMES), len(steps), 2, -1)
    d = [(f[:, i, 1] - f[:, i, 0]) / (2 * k) for i, k in enumerate(steps)]
    d1 = [(4 * d[i + 1] - d[i]) / 3 for i in range(2)]
    return (16 * d1[1] - d1[0]) / 15


def test_jvp_matches_richardson_differences():
    _, tangent = jax.jvp(outputs, (jnp.asarray(EPS),), (jnp.ones(EPS.size),))
    fd = richardson(EPS)
    rel = np.abs(np.asarray(tangent) / fd - 1)
    assert np.all(rel <= 1e-6), dict(zip(NAMES, rel.tolist()))


def test_grad_and_jacfwd_match_jvp_in_si_units():
    # With respect to a, r0 and mu at the seed's case: chain rule through eps = a r0^2/mu
    # and the SI scales, checked against the dimensionless derivative.
    a, r0, mu = 0.005, 7.0e6, ej.MU_EARTH

    def dv(a, r0, mu):
        return ej.solve(a, r0, mu).delta_v

    g = jax.grad(dv, argnums=(0, 1, 2))(a, r0, mu)
    jf = jax.jacfwd(dv, argnums=(0, 1, 2))(a, r0, mu)
    np.testing.assert_allclose(np.array(g), np.array(jf), rtol=1e-12)
    eps = a * r0**2 / mu
    v0 = np.sqrt(mu / r0)
    val, d = jax.jvp(lambda e: ej.solve(e, 1.0, 1.0).delta_v, (eps,), (1.0,))
    # delta_v = v0 * D(eps): d/da = v0 D' eps/a
    np.testing.assert_allclose(g[0], v0 * float(d) * eps / a, rtol=1e-10)
    # d/dmu = D dv0/dmu + v0 D' deps/dmu = D v0/(2 mu) - v0 D' eps/mu
    np.testing.assert_allclose(
        g[2], float(val) * v0 / (2 * mu) - v0 * float(d) * eps / mu, rtol=1e-9
    )


@pytest.mark.parametrize("engine", ["fast", "diffrax"])
def test_batched_grad_equals_per_element(engine):
    eps = np.array([2e-3, 0.05])

    def radius(e):
        return ej.solve(e, 1.0, 1.0, engine=engine).radius

    g = jax.grad(lambda e: radius(e).sum())(eps)
    singles = [float(jax.grad(lambda e: radius(e))(float(x))) for x in eps]
    np.testing.assert_allclose(g, singles, rtol=1e-12)


def test_eager_and_jitted_derivatives_agree_with_repeated_inputs():
    # Eager, the derivative rule sees concrete eps and solves each distinct one once (a
    # gather back to the inputs, transposed for grad); under jit it sorts and keeps
    # every element. Both give every element its own derivative.
    eps = jnp.array([0.05, 2e-3, 0.05, 0.2])

    def total(e):
        return ej.solve(e, 1.0, 1.0).revolutions.sum()

    eager = jax.grad(total)(eps)
    np.testing.assert_allclose(jax.jit(jax.grad(total))(eps), eager, rtol=1e-12)
    assert eager[0] == eager[2]
    _, tangent = jax.jvp(lambda e: ej.solve(e, 1.0, 1.0).revolutions, (eps,), (jnp.ones(4),))
    np.testing.assert_allclose(tangent, eager, rtol=1e-12)


@pytest.mark.parametrize("wrt", [(0,), (1,), (2,), (0, 1, 2)])
def test_vector_field_tangent_rule_matches_autodiff(wrt):
    # The hand-written tangent of the seed's vector field against JAX's derivative of
    # the same expressions, over states a trajectory passes through (v^2 > 0). The
    # arguments not differentiated are closed over, so the rule sees symbolic zeros.
    from escape_jax._physics.arclength import arc_length_parts

    def field(sigma, state, eps):
        return jnp.stack(arc_length_parts(sigma, tuple(state), eps))

    def traced(sigma, state, eps):
        return jnp.stack(arc_length_parts.fun(sigma, tuple(state), eps))

    rng = np.random.default_rng(1)
    n = 256
    sigma = rng.uniform(0.0, 1.0, n)
    eps = 10 ** rng.uniform(-7, np.log10(1 / np.sqrt(20)), n)
    radius = rng.uniform(1.0, 0.95 * 2 / (1 - sigma))
    state = np.stack([radius, rng.uniform(-0.9, 0.9, n), rng.uniform(0, 9, n), rng.normal(size=n)])
    args = list(map(jnp.asarray, (sigma, state, eps)))
    tangents = [jnp.asarray(rng.normal(size=np.shape(p))) for p in args]
    tangents[2] = tangents[2] * args[2]

    def only(f):
        def g(*chosen):
            full = list(args)
            for i, x in zip(wrt, chosen):
                full[i] = x
            return f(*full)

        return g

    primals, dirs = [args[i] for i in wrt], [tangents[i] for i in wrt]
    out, rule = jax.jvp(only(field), primals, dirs)
    ref_out, ref = jax.jvp(only(traced), primals, dirs)
    np.testing.assert_array_equal(out, ref_out)
    # Per component, against its largest magnitude: the two differ in rounding only.
    err = np.abs(np.asarray(rule) - np.asarray(ref))
    assert np.all(err <= 1e-13 * np.max(np.abs(np.asarray(ref)), axis=1, keepdims=True))


def test_vector_field_tangent_is_finite_where_the_flight_path_is_vertical():
    # At |y| = 1 (and beyond, clipped) sqrt(1 - y^2) has no derivative; the rule's guard
    # gives the one-sided value 0 there instead of the traced derivative's inf or NaN.
    from escape_jax._physics.arclength import arc_length_vector_field as field

    state = jnp.array([[1.5, 1.5, 1.5], [1.0, -1.0, 1.2], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    _, tangent = jax.jvp(lambda s: field(0.5, s, 0.01), (state,), (jnp.ones_like(state),))
    assert np.all(np.isfinite(np.asarray(tangent)))


def test_eager_derivatives_solve_each_distinct_eps_once(monkeypatch):
    # The point of the rule's place above the scheduler: under an eager jax.grad the
    # tangent solve gets the concrete eps, deduplicated (so it is bucketed by eps spread).
    from escape_jax._engines import derivative

    seen = []
    real = derivative.run_sorted

    def spy(work, run, bucket_size, *args, **kwargs):
        seen.append((type(run).__name__, isinstance(work, jax.core.Tracer), work.size))
        sizes.append(bucket_size)
        return real(work, run, bucket_size, *args, **kwargs)

    sizes = []
    monkeypatch.setattr(derivative, "run_sorted", spy)
    eps = np.array([0.05, 2e-3, 0.05, 0.2])
    jax.grad(lambda e: ej.solve(e, 1.0, 1.0).radius.sum())(eps)
    assert seen == [("WithTangents", False, 3)]
    seen.clear()
    jax.jacfwd(lambda e: ej.solve(e, 1.0, 1.0).radius)(eps)
    assert seen == [("WithTangents", False, 3)]
    # On CPU the solve with tangents runs in buckets of half the default 128 lanes.
    assert sizes == [64, 64]


def test_second_derivative_matches_differences_of_the_gradient():
    # jax.hessian nests forward mode inside the derivative rule (the rule's tangent
    # solve is itself differentiated); against central differences of jax.grad, with a
    # step far below the ripple period at eps = 0.05 (8 pi eps^2 = 0.06).
    def radius(e):
        return ej.solve(e, 1.0, 1.0, **TIGHT).radius

    eps, h = 0.05, 1e-6
    grad = jax.grad(radius)
    fd = (float(grad(eps + h)) - float(grad(eps - h))) / (2 * h)
    assert abs(float(jax.hessian(radius)(eps)) / fd - 1) <= 1e-6


@pytest.mark.parametrize("form", ["battin", "corrected"])
def test_closed_forms_have_nan_derivatives_where_they_have_no_value(form):
    # Elements: valid, invalid (a < 0), outside the forms' validity (eps = 0.5), away
    # from the seed's case (a finite exhaust velocity for Battin's, v_inf > 0 for the
    # corrected forms). A mask alone would give 0 there; the valid element keeps its
    # derivative, against a central difference of the forms themselves (smooth in eps).
    f = getattr(ej, form)
    a = jnp.array([0.01, -1.0, 0.5, 0.01])
    other = {"battin": {"exhaust_velocity": jnp.array([jnp.inf, jnp.inf, jnp.inf, 3.0])}}
    other["corrected"] = {"v_inf": jnp.array([0.0, 0.0, 0.0, 0.1])}
    kw = other[form]
    for q in ("delta_v", "radius", "time", "flight_path_angle", "eps"):
        g = np.asarray(jax.grad(lambda a: getattr(f(a, 1.0, 1.0, **kw), q).sum())(a))
        value = np.asarray(getattr(f(a, 1.0, 1.0, **kw), q))
        np.testing.assert_array_equal(np.isnan(g), np.isnan(value), err_msg=q)
        if q in ("delta_v", "radius", "time"):
            assert np.isnan(g[1:]).all() and np.isfinite(g[0]), (q, g)
            h = 1e-6
            fd = float(getattr(f(0.01 + h, 1.0, 1.0), q)) - float(getattr(f(0.01 - h, 1.0, 1.0), q))
            np.testing.assert_allclose(g[0], fd / (2 * h), rtol=1e-6, err_msg=q)


def test_reverse_mode_of_the_finite_exhaust_velocity_forms():
    # corrected() picks between its two families of forms; the NaN derivative of the
    # family not picked must not reach jax.grad (a zero cotangent times NaN). Against
    # forward mode and central differences, at a point where the forms have a value.
    def delta_v(a, c):
        return ej.corrected(a, 7e6, exhaust_velocity=c).delta_v

    a, c = 0.005, 30000.0
    rev = jax.grad(delta_v, argnums=(0, 1))(a, c)
    fwd = jax.jacfwd(delta_v, argnums=(0, 1))(a, c)
    fd = (
        (delta_v(a * (1 + 1e-6), c) - delta_v(a * (1 - 1e-6), c)) / (2e-6 * a),
        (delta_v(a, c * (1 + 1e-6)) - delta_v(a, c * (1 - 1e-6))) / (2e-6 * c),
    )
    for r, f, d in zip(rev, fwd, fd):
        assert np.isfinite(float(r))
        np.testing.assert_allclose(float(r), float(f), rtol=1e-12)
        np.testing.assert_allclose(float(r), float(d), rtol=1e-6)
