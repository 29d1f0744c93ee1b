"""`newton_bracketed`, the root finder of `design` and `applicability`: Newton where it
stays in the bracket, bisection where not, batched, asking only for the elements left."""

import numpy as np

from escape_jax._workflows.roots import newton_bracketed


def test_newton_converges_quadratically_and_asks_only_for_active_elements():
    # g(x) = x^2 - c: the roots sqrt(c), from brackets [0.5, 4].
    c = np.array([1.0, 2.0, 3.0, 9.0])
    asked = []

    def residual_and_slope(x, k):
        asked.append(k.copy())
        return x**2 - c[k], 2 * x

    lo, hi = np.full(4, 0.5), np.full(4, 4.0)
    roots = newton_bracketed(residual_and_slope, lo, hi, lo**2 - c, xtol=1e-14, max_iterations=50)
    assert roots.converged.all()
    np.testing.assert_allclose(roots.x, np.sqrt(c), rtol=1e-15)
    assert np.all(roots.iterations <= 8) and np.all(roots.newton_steps >= 4)
    assert np.all((roots.lo <= roots.x) & (roots.x <= roots.hi))
    # Each element is evaluated while it is searched, and not after.
    counts = np.bincount(np.concatenate(asked), minlength=4)
    np.testing.assert_array_equal(counts, roots.iterations)
    assert lo.tolist() == [0.5] * 4  # the caller's brackets are left alone


def test_steps_leaving_the_bracket_bisect():
    # atan(x - s) has a tiny slope far from its root: Newton from the middle of a wide
    # bracket overshoots, bisection takes over, Newton finishes.
    s = np.array([0.3, -7.0, 12.5])

    def residual_and_slope(x, k):
        u = x - s[k]
        return np.arctan(u), 1.0 / (1.0 + u**2)

    lo, hi = np.full(3, -20.0), np.full(3, 30.0)
    roots = newton_bracketed(
        residual_and_slope, lo, hi, np.arctan(lo - s), xtol=1e-12, max_iterations=100
    )
    assert roots.converged.all()
    np.testing.assert_allclose(roots.x, s, atol=1e-12)
    assert np.all(roots.newton_steps < roots.iterations)  # some steps bisected


def test_a_residual_that_does_not_evaluate_keeps_the_bracket():
    # x^2 - 1/16 on [0, 3], NaN on (0.42, 0.43), where the second Newton step lands: the
    # bracket is kept, bisection goes on, Newton finishes at 1/4.
    seen = []

    def residual_and_slope(x, k):
        hole = (x > 0.42) & (x < 0.43)
        seen.extend(hole)
        return np.where(hole, np.nan, x**2 - 0.0625), np.where(hole, np.nan, 2 * x)

    lo, hi = np.array([0.0]), np.array([3.0])
    roots = newton_bracketed(residual_and_slope, lo, hi, [-1.0], xtol=1e-12, max_iterations=60)
    assert any(seen) and roots.converged.all()
    np.testing.assert_allclose(roots.x, 0.25, rtol=1e-12)
    # Where the bracket's middle itself does not evaluate, no root is claimed.
    seen.clear()
    roots = newton_bracketed(
        residual_and_slope, np.array([0.0]), np.array([0.85]), [-1.0], xtol=1e-12,
        max_iterations=10,
    )  # fmt: skip
    assert all(seen) and not roots.converged.any() and roots.iterations.tolist() == [10]
