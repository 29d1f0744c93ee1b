"""The fast general engine's own pieces: its vectorised sine and cosine, the delta-v, time
and propellant from its mass-growth state, and the hand-written tangent of its field.

The engine as a whole (against diffrax, the Cartesian run, differences and the accuracy
law) is tested in tests/test_general.py.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from escape_jax._physics import energy as _general


# The references are computed in long double (80-bit on x86-64: 64 bits of mantissa).
def _ulps(x, ref):
    ref64 = ref.astype(np.float64)
    return np.abs(np.longdouble(x) - ref) / np.spacing(np.abs(ref64))


def test_sincos_of_a_flight_path_angle():
    # Measured: the sine within 1.9 ulp, the cosine 2.5 ulp for |x| <= 1 (e0 = 0.8 gives
    # |gamma| <= 0.93); the cosine 3.9 ulp at |x| <= 1.2, where it is small.
    x = np.linspace(-1.2, 1.2, 240_001)
    s, c = (np.asarray(v) for v in jax.jit(_general.sincos)(jnp.asarray(x)))
    rs, rc = np.sin(np.longdouble(x)), np.cos(np.longdouble(x))
    inner = np.abs(x) <= 1.0
    assert np.max(_ulps(s, rs)) <= 2.0
    assert np.max(_ulps(c, rc)[inner]) <= 2.5
    assert np.max(_ulps(c, rc)) <= 4.0
    assert np.all(s[x == 0.0] == 0.0) and np.all(c[x == 0.0] == 1.0)


@pytest.mark.parametrize("kappa", [0.0, 1e-300, 1e-15, 1e-10, 1e-6, 9.99e-4, 1e-3, 0.1, 3.0])
def test_from_growth(kappa):
    # x = (exp(kappa w) - 1)/kappa: w = log1p(kappa x)/kappa, t = x/(eps (1 + kappa x)),
    # propellant kappa x/(1 + kappa x); at kappa = 0, w = x, t = x/eps, 0. References in
    # long double (log1p is accurate there too). Measured: within 2.3e-16 relative.
    x = np.array([0.0, 1e-8, 0.3, 1.0, 2.0, 6.0, 134.0])
    eps = 1e-3
    w, t, pf = (np.asarray(v) for v in jax.jit(_general.from_growth)(x, eps, kappa))
    xl, kl = np.longdouble(x), np.longdouble(kappa)
    z = kl * xl
    ref_w = xl if kappa == 0.0 else np.log1p(z) / kl
    # (At kappa = 1e-300 the propellant fraction 1e-308 is subnormal: XLA flushes it to 0.)
    for got, want in ((w, ref_w), (t, xl / (np.longdouble(eps) * (1 + z))), (pf, z / (1 + z))):
        np.testing.assert_allclose(got, want.astype(np.float64), rtol=5e-16, atol=1e-307)
    # The inverse: growth_from_delta_v(w) gives x back (the macro phase's hand-off).
    back = np.asarray(jax.jit(_general.growth_from_delta_v)(w, kappa))
    np.testing.assert_allclose(back, x, rtol=2e-15, atol=0)


def test_from_growth_derivatives():
    # dw/dkappa = x^2 psi'(kappa x), psi(z) = log1p(z)/z, -x^2/2 at kappa = 0; dw/dx =
    # 1/(1 + kappa x); dt/deps = -t/eps; and the inverse's dx/dw = exp(kappa w).
    x, eps = 1.7, 2e-3
    f = jax.jit(jax.jacfwd(_general.from_growth, argnums=(0, 1, 2)))
    g = jax.jit(jax.grad(_general.growth_from_delta_v, argnums=(0, 1)))
    for kappa in (0.0, 1e-12, 5e-4 / x, 2e-3 / x, 0.5):
        (dw_dx, dw_deps, dw_dkappa), (_, dt_deps, _), _ = f(x, eps, kappa)
        z = np.longdouble(kappa * x)
        # psi'(z) = 1/(z (1 + z)) - log1p(z)/z^2, in long double; its series
        # sum_n (-1)^n n z^(n-1)/(n+1) where that cancels.
        if z < 0.01:
            dpsi = sum((-1) ** n * n * z ** (n - 1) / np.longdouble(n + 1) for n in range(1, 30))
        else:
            dpsi = 1 / (z * (1 + z)) - np.log1p(z) / (z * z)
        dpsi = float(dpsi)
        assert float(dw_dkappa) == pytest.approx(x * x * dpsi, rel=1e-13)
        assert float(dw_dx) == pytest.approx(1.0 / (1.0 + kappa * x), rel=1e-14)
        assert float(dw_deps) == 0.0
        w, t, _ = (float(v) for v in _general.from_growth(x, eps, kappa))
        assert float(dt_deps) == pytest.approx(-t / eps, rel=1e-14)
        dx_dw, dx_dkappa = g(w, kappa)
        assert float(dx_dw) == pytest.approx(np.exp(kappa * w), rel=1e-14)
        # dx/dkappa = w^2 phi'(kappa w), phi(z) = expm1(z)/z: w^2/2 at kappa = 0.
        z = np.longdouble(kappa) * np.longdouble(w)
        if z < 0.01:
            terms = (n * z ** (n - 1) / np.longdouble(math.factorial(n + 1)) for n in range(1, 30))
            dphi = sum(terms)
        else:
            dphi = (z * np.exp(z) - np.expm1(z)) / (z * z)
        assert float(dx_dkappa) == pytest.approx(w * w * float(dphi), rel=1e-13)


def _field_inputs(batch, seed=0):
    rng = np.random.default_rng(seed)

    def uniform(lo, hi):
        return jnp.asarray(rng.uniform(lo, hi, batch))

    # r < 2 keeps v^2 = 2 (E + 1/r) positive for every E > -0.5.
    state = (uniform(1, 1.9), uniform(0, 50), uniform(-0.9, 0.9), uniform(0, 2), uniform(0, 90))
    args = (jnp.asarray(10 ** rng.uniform(-5, 0, batch)), uniform(0, 3), uniform(-0.5, -0.05))
    args = (*args, -args[2] + uniform(0, 0.5))  # span = E1 - E0 > 0
    return uniform(0, 1), state, args, rng


@pytest.mark.parametrize("batch", [4, 64])  # without and with the state gather (`_rows`)
def test_field_tangent_is_the_derivative_of_the_field(batch):
    # The hand-written rule against JAX's derivative of the same primal code, one input
    # direction at a time (sigma, the five states, the four arguments) and all at once.
    # Measured: within 7e-16 of the largest tangent component of each output.
    sigma, state, args, rng = _field_inputs(batch)

    def primal(sigma, state, args):
        return tuple(args[3] * gi for gi in _general._energy_terms(sigma, state, args)[1])

    hand = jax.jit(lambda p, t: jax.jvp(_general.energy_field_batched, p, t))
    traced = jax.jit(lambda p, t: jax.jvp(primal, p, t))
    flat = [sigma, *state, *args]
    for direction in [*range(len(flat)), None]:
        t = [jnp.asarray(rng.normal(size=batch)) for _ in flat]
        if direction is not None:
            t = [ti if i == direction else jnp.zeros(batch) for i, ti in enumerate(t)]
        tangents = (t[0], tuple(t[1:6]), tuple(t[6:]))
        out_h, dh = hand((sigma, state, args), tangents)
        out_t, dt = traced((sigma, state, args), tangents)
        # The same code, compiled apart: rounding (relative to each output's largest
        # value: 1 - 1/(r v^2) in the angle's rate cancels).
        for a, b in zip(out_h, out_t):
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-15 * float(jnp.max(jnp.abs(b))))
        for a, b in zip(dh, dt):
            scale = float(jnp.max(jnp.abs(b)))
            np.testing.assert_allclose(a, b, rtol=0, atol=4e-15 * scale + 1e-300)


def test_field_agrees_with_the_diffrax_engines_field():
    # energy_vector_field (six components: the delta-v w and the time included) and the
    # fast field (five, with x = (exp(kappa w) - 1)/kappa for w) on the same states:
    # dx/dsigma = exp(kappa w) dw/dsigma. Measured: within 1.3e-15 relative.
    sigma, state, args, _ = _field_inputs(16, seed=1)
    r, theta, gamma, w, s = state
    six = jnp.stack([r, theta, gamma, w, jnp.zeros_like(r), s])
    ref = jax.vmap(_general.energy_vector_field, in_axes=(0, 1, 0))(sigma, six, args).T
    x = _general.growth_from_delta_v(w, args[1])
    fast = jax.jit(_general.energy_field_batched)(sigma, (r, theta, gamma, x, s), args)
    dx = ref[3] * jnp.exp(args[1] * w)
    for got, want in zip(fast, (ref[0], ref[1], ref[2], dx, ref[5])):
        np.testing.assert_allclose(got, want, rtol=4e-15, atol=0)
