"""Outputs carry their meaning: units, CF attributes, JSON schema, versions."""

import csv
import json

import numpy as np
import pint
import pint_xarray  # noqa: F401 (registers the .pint accessor)
import pytest
import xarray as xr

import escape_jax as ej
from escape_jax._core.fields import field, FIELD_TABLE, header_name, SCHEMA_VERSION
from escape_jax._workflows.sweep import run_sweep, Sweep
from escape_jax.cli import main


A = np.array([4e-3, 5e-3])
R0 = np.array([7e6, 8e6, 9e6])


@pytest.fixture(scope="module")
def grid_nc(tmp_path_factory):
    out = tmp_path_factory.mktemp("nc")
    sweep = Sweep.from_grid(A, R0, ej.MU_EARTH, chunk_size=4)
    run_sweep(sweep, out / "g.csv", netcdf=out / "g.nc", progress=False)
    return out


def test_netcdf_units_and_cf_attributes(grid_nc):
    with xr.open_dataset(grid_nc / "g.nc", engine="h5netcdf") as ds:
        assert ds.attrs["Conventions"].startswith("CF-")
        assert f"escape_jax {ej.__version__}" in ds.attrs["history"]
        assert "max_steps=16777216" in ds.attrs["history"] and "jax " in ds.attrs["history"]
        for name, var in ds.variables.items():
            if name == "status":
                assert list(var.attrs["flag_values"]) == [int(s) for s in ej.Status]
                assert var.attrs["flag_meanings"].split() == [s.name for s in ej.Status]
                continue
            assert var.attrs["long_name"], name
            assert var.attrs["units"] == field(name).unit, name
        # The corrected forms carry the unit of their quantity (they used to say "1").
        assert ds["corrected_radius"].attrs["units"] == "m"
        assert ds["corrected_time"].attrs["units"] == "s"
        assert ds["relative_error_radius"].attrs["units"] == "1"
        quantified = ds.pint.quantify()
        km = quantified["radius"].pint.to("km").pint.magnitude
        direct = ej.solve(A[:, None], R0[None, :])
        np.testing.assert_allclose(km, np.asarray(direct.radius) / 1e3, rtol=1e-14)
        assert quantified["delta_v"].pint.units == pint.Unit("m/s")
        assert str(quantified["mu"].pint.units) == "meter ** 3 / second ** 2"


def test_csv_headers_carry_units_and_read_back_as_pairs(grid_nc, tmp_path):
    with open(grid_nc / "g.csv", newline="") as f:
        header = next(csv.reader(f))
    assert "radius [m]" in header and "a [m/s^2]" in header and "status" in header
    assert "corrected_time [s]" in header and "relative_error_radius [1]" in header
    assert all(header_name(h)[0] in FIELD_TABLE or field(header_name(h)[0]) for h in header)
    # The output of one sweep is a valid pairs file for another: same numbers.
    out = tmp_path / "again.csv"
    argv = ["sweep", "--pairs", str(grid_nc / "g.csv"), "--out", str(out), "--no-progress"]
    assert main(argv) == 0
    assert out.read_bytes() == (grid_nc / "g.csv").read_bytes()


def test_pairs_header_units_apply_to_bare_numbers(tmp_path):
    pairs = tmp_path / "p.csv"
    pairs.write_text("a [mm/s^2],r0 [km]\n5,7000\n5e-3 m/s^2,7e6 m\n")
    out = tmp_path / "o.csv"
    assert main(["sweep", "--pairs", str(pairs), "--out", str(out), "--no-progress"]) == 0
    with open(out, newline="") as f:
        rows = list(csv.DictReader(f))
    assert [float(r["r0 [m]"]) for r in rows] == [7e6, 7e6]
    assert [float(r["a [m/s^2]"]) for r in rows] == [5e-3, 5e-3]


def test_to_xarray_and_to_dataframe():
    r = ej.solve(A[:, None], R0[None, :])
    ds = r.to_xarray(("a", "r0"), {"a": A, "r0": R0, "mu": ej.MU_EARTH})
    assert ds["radius"].dims == ("a", "r0") and ds["radius"].attrs["units"] == "m"
    assert ds["a"].attrs["units"] == "m/s^2" and float(ds["mu"]) == ej.MU_EARTH
    np.testing.assert_array_equal(ds["time"].values, r.time)
    assert ds["status"].attrs["flag_meanings"].startswith("ok max_steps_reached")
    assert ej.solve(0.005, 7e6).to_xarray()["radius"].dims == ()
    assert r.to_xarray()["radius"].dims == ("dim_0", "dim_1")
    with pytest.raises(ValueError, match="dims must name each of the 2 axes"):
        r.to_xarray(("a",))
    frame = r.to_dataframe(("a", "r0"), {"a": A, "r0": R0})
    assert len(frame) == 6 and frame.attrs["units"]["radius"] == "m"
    assert frame.loc[(A[1], R0[2]), "radius"] == float(r.radius[1, 2])


def _json(capsys, argv):
    code = main(argv)
    assert code in (0, 3)
    out = json.loads(capsys.readouterr().out)
    assert out["schema_version"] == SCHEMA_VERSION
    assert out["versions"]["escape_jax"] == ej.__version__ and "jax" in out["versions"]
    return out


def test_every_json_output_has_schema_units_and_versions(capsys, tmp_path):
    solved = _json(capsys, ["solve", "--a", "0.005", "--r0", "7000km", "--json"])
    assert solved["units"]["radius"] == "m" and solved["units"]["a"] == "m/s^2"
    assert solved["settings"]["rtol"] == 1e-13
    bound = _json(
        capsys, ["boundary", "--quantity", "path", "--tol", "0.05", "--eps-min", "1e-4", "--json"]
    )
    assert bound["units"]["eps"] == "1"
    np.testing.assert_allclose(bound["intervals"][0][1], 0.05**2 / 20**0.5, rtol=1e-9)
    swept = _json(
        capsys,
        ["sweep", "--a-lin", "1e-3", "2e-3", "2", "--r0-lin", "7000km", "8000km", "2"]
        + ["--out", str(tmp_path / "s.csv"), "--json"],
    )
    assert swept["settings"]["max_steps"] == ej.DEFAULT_MAX_STEPS and swept["ok"] == 4
    bodies = _json(capsys, ["bodies", "--json"])
    assert bodies["bodies"]["mars"] == {"mu": ej.BODIES["mars"], "radius": ej.RADII["mars"]}
    assert bodies["units"] == {"mu": "m^3/s^2", "radius": "m"}


def test_status_prints_by_name():
    s = ej.Status.inside_body
    assert (str(s), f"{s}", f"{s:>13}", f"{s:d}", int(s)) == (
        "inside_body",
        "inside_body",
        "  inside_body",
        "8",
        8,
    )
    assert json.loads(json.dumps({"s": s})) == {"s": 8}  # a code in JSON, as before


def test_a_result_reads_itself():
    r = ej.solve(0.005, 7e6)
    text = repr(r)
    assert str(r) == text and text.startswith(
        f"EscapeResult(status=ok, num_steps={int(r.num_steps):,})"
    )
    assert f"radius              = {float(r.radius) / 1e3:,.7g} km" in text
    assert f"delta_v             = {float(r.delta_v):,.7g} m/s" in text
    assert f"({float(r.time) / 86400:,.5g} d)" in text and "f64[]" not in text
    # A small batch: every element, statuses by name.
    small = ej.solve(np.array([0.005, -1.0]), 7e6, throw=False)
    text = repr(small)
    assert "shape=(2,), 2 elements: 1 ok, 1 invalid_input" in text
    assert "status              = [ok, invalid_input]" in text
    assert f"[{float(r.radius) / 1e3:,.7g} km, nan]" in text
    # A large one: the shape, the status counts and the ranges over the elements solved.
    big = ej.solve(np.full((4, 3), 0.005), np.array([7e6, 6e6, 7e6]), throw=False)
    text = repr(big)
    assert "shape=(4, 3), 12 elements: 8 ok, 4 inside_body" in text
    assert f"radius              in [{float(r.radius) / 1e3:,.7g} km, " in text
    # A scalar failure names its status and says why.
    bad = ej.solve(0.005, 6e6, throw=False)
    assert repr(bad).startswith(
        f"EscapeResult(status=inside_body ({ej.Status.inside_body.message})"
    )
    # Traced, it prints as equinox prints a module.
    import jax

    seen = []
    jax.jit(lambda a: seen.append(repr(ej.solve(a, 7e6))) or 0.0)(0.005)
    assert "f64[]" in seen[0]


def test_sphere_of_influence_is_the_laplace_radius():
    # Curtis, Orbital Mechanics for Engineering Students, Table 8.1 (radii of the
    # spheres of influence, km); the masses and orbits differ slightly from BODIES'.
    for body, km in {"earth": 925e3, "moon": 66.1e3, "mars": 577e3, "jupiter": 48.2e6}.items():
        np.testing.assert_allclose(ej.sphere_of_influence(body) / 1e3, km, rtol=5e-3, err_msg=body)
    assert ej.sphere_of_influence("Sun") == np.inf
    assert (
        field("beyond_sphere_of_influence").unit == "" and field("sphere_of_influence").unit == "m"
    )
    assert field("c3").unit == "m^2/s^2" and ej.SI_UNITS["c3"] == "m^2/s^2"
