"""Verner's 9(8) pair: order conditions, observed order, and the fast engine against diffrax."""

from functools import cache

import diffrax as dfx
import numpy as np
import pytest

import escape_jax as ej
from escape_jax._physics.tableaus import VERN9_TABLEAU


def _graft(tree):
    """Every tree made by adding one leaf to `tree` (a tree: the sorted tuple of its children)."""
    out = {tuple(sorted(tree + ((),)))}
    for i, child in enumerate(tree):
        for grown in _graft(child):
            out.add(tuple(sorted(tree[:i] + (grown,) + tree[i + 1 :])))
    return out


@cache
def rooted_trees(order: int) -> frozenset:
    if order == 1:
        return frozenset({()})
    return frozenset(g for t in rooted_trees(order - 1) for g in _graft(t))


def _order(tree) -> int:
    return 1 + sum(_order(c) for c in tree)


def _density(tree) -> int:  # gamma(t): the condition is b . Phi(t) = 1 / gamma(t)
    out = _order(tree)
    for c in tree:
        out *= _density(c)
    return out


def _weights(tree, a):  # the elementary weight vector Phi(t), one entry per stage
    out = np.ones(a.shape[0])
    for c in tree:
        out = out * (a @ _weights(c, a))
    return out


def _matrix(tableau):
    s = len(tableau.b_sol)
    a = np.zeros((s, s))
    for i, row in enumerate(tableau.a_lower):
        a[i + 1, : len(row)] = row
    return a, np.concatenate([[0.0], tableau.c])


def _residuals(b, a, order):
    return [abs(b @ _weights(t, a) - 1.0 / _density(t)) for t in rooted_trees(order)]


def test_tree_count():  # the number of rooted trees (OEIS A000081): the generator is complete
    assert [len(rooted_trees(n)) for n in range(1, 10)] == [1, 1, 2, 4, 9, 20, 48, 115, 286]


def test_vern9_order_conditions():
    a, c = _matrix(VERN9_TABLEAU)
    b = VERN9_TABLEAU.b_sol
    embedded = b + VERN9_TABLEAU.b_error
    assert np.max(np.abs(a.sum(axis=1) - c)) < 1e-14
    assert abs(b.sum() - 1) < 1e-15 and abs(embedded.sum() - 1) < 1e-15
    for k in range(9):
        assert abs(b @ c**k - 1 / (k + 1)) < 1e-14, k
    # Every one of the 486 conditions up to order 9 for the solution, the 200 up to order
    # 8 for the embedded method; and the embedded method is not of order 9 (else the
    # error estimate would vanish to leading order).
    assert max(max(_residuals(b, a, p)) for p in range(1, 10)) < 1e-14
    assert max(max(_residuals(embedded, a, p)) for p in range(1, 9)) < 1e-14
    assert max(_residuals(embedded, a, 9)) > 1e-6
    assert not VERN9_TABLEAU.fsal and ej.Vern9().order(None) == 9


def test_order_checker_rejects_dopri8_at_order_9():  # the check tells orders apart
    a, _ = _matrix(dfx.Dopri8.tableau)
    b = dfx.Dopri8.tableau.b_sol
    assert max(max(_residuals(b, a, p)) for p in range(1, 9)) < 1e-14
    assert max(_residuals(b, a, 9)) > 1e-7


def _kepler(y):
    x, v = y[:2], y[2:]
    return np.concatenate([v, -x / np.linalg.norm(x) ** 3])


def _rk_fixed(tableau, f, y, t_end, n):
    a, _ = _matrix(tableau)
    h = t_end / n
    for _ in range(n):
        k = []
        for i in range(len(tableau.b_sol)):
            k.append(f(y + h * sum(a[i, j] * k[j] for j in range(i))))
        y = y + h * sum(bi * ki for bi, ki in zip(tableau.b_sol, k))
    return y


def test_vern9_converges_at_order_9_on_a_kepler_orbit():
    # One period of an orbit of eccentricity 0.6 returns to its start exactly.
    e = 0.6
    y0 = np.array([1 - e, 0.0, 0.0, np.sqrt((1 + e) / (1 - e))])
    errors = [
        np.max(np.abs(_rk_fixed(VERN9_TABLEAU, _kepler, y0, 2 * np.pi, n) - y0))
        for n in (60, 120, 240)
    ]
    observed = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert errors[-1] > 1e-13  # above rounding, so the ratio measures truncation
    assert np.all((observed > 8.5) & (observed < 9.8)), (errors, observed)


EPS = np.array([2e-3, 0.02, 0.1, 0.4])


@pytest.mark.parametrize("tol", [1e-10, 1e-13])
def test_fast_vern9_matches_diffrax(tol):
    kw = dict(rtol=tol, atol=tol, solver=ej.Vern9())
    fast = ej.solve(EPS, 1.0, 1.0, engine="fast", **kw)
    ref = ej.solve(EPS, 1.0, 1.0, engine="diffrax", **kw)
    for q in ("radius", "time", "revolutions", "path"):
        np.testing.assert_allclose(
            np.asarray(getattr(fast, q)), np.asarray(getattr(ref, q)), rtol=2e-12, err_msg=q
        )
    # The same controller: step counts equal up to the rounding of a step's acceptance
    # (the Dopri8 pair differs by as much: 2 of about 300 steps).
    assert np.all(np.abs(np.asarray(fast.num_steps) - np.asarray(ref.num_steps)) <= 3)


def test_vern9_and_dopri8_agree_and_dopri8_stays_the_default():
    vern9 = ej.solve(EPS, 1.0, 1.0, solver=ej.Vern9())
    dopri8 = ej.solve(EPS, 1.0, 1.0, solver=dfx.Dopri8())
    default = ej.solve(EPS, 1.0, 1.0)
    for q in ("radius", "time", "revolutions"):
        np.testing.assert_allclose(
            np.asarray(getattr(vern9, q)), np.asarray(getattr(dopri8, q)), rtol=1e-11
        )
        np.testing.assert_array_equal(np.asarray(getattr(default, q)), getattr(dopri8, q))
