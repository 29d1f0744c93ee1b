"""Derivatives through the solver against Richardson-extrapolated central differences.

The outputs carry a ripple with period about one revolution, `d eps ~ 8 pi eps^2`
(DESIGN.md section 2): the difference steps are a small fraction of it, and the solves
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
