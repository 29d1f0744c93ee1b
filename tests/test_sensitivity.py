"""Sensitivities against Richardson differences and against the scaling invariants.

The outputs carry a ripple of period about one revolution, `d eps ~ 8 pi eps^2`
(docs/physics.md): the difference steps are 1/16 of it (as in test_gradients.py), and
the solves are tight (rtol = atol = 1e-14).
"""

import numpy as np

import escape_jax as ej


TIGHT = {"rtol": 1e-14, "atol": 1e-14}
R0 = 7.0e6
MU = ej.MU_EARTH
EPS = np.array([1e-3, 1e-2, 0.1])
A = EPS * MU / R0**2
OUTPUTS = ("radius", "time", "delta_v", "revolutions")


def richardson(f, x, rel):
    """d f / d x by central differences at relative steps rel, rel/2, rel/4 (O(h^6))."""
    steps = [x * rel, x * rel / 2, x * rel / 4]
    d = [(f(x + h) - f(x - h)) / (2 * h) for h in steps]
    d1 = [(4 * d[i + 1] - d[i]) / 3 for i in range(2)]
    return (16 * d1[1] - d1[0]) / 15


def test_derivatives_match_richardson_differences():
    s = ej.sensitivities(A, R0, MU, **TIGHT)
    # Relative step in eps: 1/16 of the ripple period 8 pi eps^2, at most 1e-3.
    rel_eps = np.minimum(8 * np.pi * EPS / 16, 1e-3)
    args = {"a": A, "r0": np.full(3, R0), "mu": np.full(3, MU)}
    for name, per_eps in (("a", 1.0), ("r0", 0.5), ("mu", 1.0)):  # eps ~ a r0^2 / mu

        def f(x, name=name):
            r = ej.solve(**{**args, name: x}, **TIGHT)
            return {o: np.asarray(getattr(r, o)) for o in OUTPUTS}

        steps = rel_eps * per_eps
        fd = {o: richardson(lambda x, o=o: f(x)[o], args[name], steps) for o in OUTPUTS}
        for o in OUTPUTS:
            np.testing.assert_allclose(
                s.derivatives[o][name], fd[o], rtol=1e-6, err_msg=f"d {o} / d {name}"
            )


def test_exhaust_velocity_derivative_matches_differences():
    a, c = 1e-2 * MU / R0**2, 2.0e4
    s = ej.sensitivities(a, R0, MU, exhaust_velocity=c, **TIGHT)
    assert s.inputs == ("a", "r0", "mu", "exhaust_velocity")
    assert "propellant_fraction" in s.outputs

    def pf(x):
        return np.asarray(ej.solve(a, R0, MU, exhaust_velocity=x, **TIGHT).propellant_fraction)

    fd = richardson(pf, c, 1e-3)
    np.testing.assert_allclose(
        s.derivatives["propellant_fraction"]["exhaust_velocity"], fd, rtol=1e-6
    )


def test_elasticities_obey_the_scaling_invariants():
    # Seed's case: output = scale(r0, mu) * F(eps), eps = a r0^2 / mu, so
    # E_r0 = k_r0 + 2 E_a and E_mu = k_mu - E_a with the scale's exponents (k_r0, k_mu):
    # radius (1, 0), revolutions (0, 0), time (3/2, -1/2), delta_v (-1/2, 1/2), path (1, 0).
    s = ej.sensitivities(A, R0, MU)
    assert s.inputs == ("a", "r0", "mu") and "propellant_fraction" not in s.outputs
    e = s.elasticities
    scale = {"path": (1, 0), "radius": (1, 0), "revolutions": (0, 0), "time": (1.5, -0.5)}
    scale["delta_v"] = (-0.5, 0.5)
    for o, (k_r0, k_mu) in scale.items():
        ea = np.asarray(e[o]["a"])
        np.testing.assert_allclose(e[o]["r0"], k_r0 + 2 * ea, rtol=0, atol=1e-9, err_msg=o)
        np.testing.assert_allclose(e[o]["mu"], k_mu - ea, rtol=0, atol=1e-9, err_msg=o)
    # path = r0 / (2 eps) exactly; delta_v = a t, so E_a(delta_v) = 1 + E_a(time).
    np.testing.assert_allclose(e["path"]["a"], -1.0, atol=1e-9)
    np.testing.assert_allclose(e["delta_v"]["a"], 1 + np.asarray(e["time"]["a"]), atol=1e-9)
    # Small eps: revolutions ~ 1/(8 pi eps) + c3, so E_a = -1/(1 + 8 pi eps c3) -> -1
    # (measured -0.9968 at eps = 1e-3, -0.9766 at 1e-2).
    assert np.all(np.abs(np.asarray(e["revolutions"]["a"])[:2] + 1) < 0.025)


def test_cli_solve_sensitivities(capsys):
    import json

    from escape_jax import cli

    assert cli.main(["solve", "--a", "1e-3", "--r0", "7000km", "--sensitivities"]) == 0
    assert "elasticities d ln(output) / d ln(input)" in capsys.readouterr().out
    argv = ["solve", "--a", "1e-3", "--r0", "7000km", "--sensitivities", "--json"]
    assert cli.main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    el = out["elasticities"]
    assert set(el["radius"]) == {"a", "r0", "mu"}
    assert abs(el["path"]["a"] + 1) < 1e-9
    assert abs(el["revolutions"]["r0"] - 2 * el["revolutions"]["a"]) < 1e-9
