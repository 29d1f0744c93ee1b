"""The `escape-jax` command: JSON contract, table, and one-line errors."""

import inspect
import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

import escape_jax as ej
from escape_jax.cli import main


def run_json(capsys, *argv):
    assert main(list(argv)) == 0
    return json.loads(capsys.readouterr().out)


def test_solve_json_contract_dimensionless(capsys):
    out = run_json(capsys, "solve", "--a", "0.01", "--r0", "1", "--mu", "1", "--json")
    assert out["eps"] == 0.01
    keys = {"path", "radius", "time", "delta_v", "revolutions", "flight_path_angle"}
    assert set(out["numeric"]) == keys | {"propellant_fraction"}
    assert set(out["battin"]) == keys
    assert set(out["relative_error"]) == set(ej.QUANTITIES)
    num = ej.solve(0.01, 1.0, 1.0)
    for k in keys | {"propellant_fraction"}:
        assert out["numeric"][k] == float(getattr(num, k))
    assert out["numeric"]["propellant_fraction"] == 0.0
    assert out["inputs"]["exhaust_velocity"] is None  # infinite: constant acceleration
    assert out["battin"]["flight_path_angle"] is None
    np.testing.assert_allclose(out["relative_error"]["path"], 20**0.25 * 0.1, rtol=1e-12)


def test_solve_json_units_and_body(capsys):
    km = run_json(capsys, "solve", "--a", "0.005", "--r0", "7000km", "--json")
    si = run_json(capsys, "solve", "--a", "0.005", "--r0", "7e6", "--body", "Earth", "--json")
    assert km == si
    assert km["inputs"]["r0"] == 7.0e6 and km["inputs"]["mu"] == ej.MU_EARTH
    mars = run_json(capsys, "solve", "--a", "0.005", "--r0", "7000km", "--body", "mars", "--json")
    assert mars["inputs"]["mu"] == ej.BODIES["mars"]


def test_outside_battin_validity(capsys):
    out = run_json(capsys, "solve", "--a", "0.5", "--r0", "1", "--mu", "1", "--json")
    assert out["battin_valid"] is False
    assert all(v is None for v in out["battin"].values())
    assert main(["solve", "--a", "0.5", "--r0", "1", "--mu", "1"]) == 0
    assert "do not apply here" in capsys.readouterr().out


def test_table(capsys):
    assert main(["solve", "--a", "0.005", "--r0", "7000km"]) == 0
    text = capsys.readouterr().out
    for word in ("numeric", "Battin", "rel. error", "revolutions to escape", "km", "m/s", " d)"):
        assert word in text


@pytest.mark.parametrize(
    "argv, message",
    [
        (
            ["--a", "-1", "--r0", "1", "--mu", "1"],
            "a must be positive and finite, got a='-1'",
        ),
        (["--a", "0.01", "--r0", "7000 parsecs"], "r0: unknown unit 'parsecs'"),
        (["--a", "0.01", "--r0", "1", "--body", "vulcan"], "unknown body 'vulcan'"),
        (["--a", "1e-9", "--r0", "1", "--mu", "1", "--max-steps", "10000"], "revolutions"),
        (["--a", "0.01", "--r0", "1", "--mu", "1", "--atol", "-1"], "atol must be a number"),
    ],
)
def test_errors_are_one_line(capsys, argv, message):
    assert main(["solve", *argv]) == 2
    err = capsys.readouterr().err
    assert message in err
    assert err.count("\n") == 1 and "Traceback" not in err


def test_console_script_installed():
    exe = shutil.which("escape-jax") or shutil.which("escape-jax", path=sys.prefix + "/bin")
    assert exe is not None
    proc = subprocess.run(
        [exe, "solve", "--a", "0", "--r0", "1", "--mu", "1"], capture_output=True, text=True
    )
    assert proc.returncode == 2
    assert (
        proc.stderr.strip() == "escape-jax solve: error: a must be positive and finite, got a='0'"
    )


def test_max_steps_option_default_is_the_library_default():
    from escape_jax.cli import build_parser

    for argv in (
        ["solve", "--a", "1", "--r0", "1"],
        ["sweep"],
        ["boundary", "--quantity", "path", "--tol", "0.1"],
        ["fit"],
    ):
        assert build_parser().parse_args(argv).max_steps == ej.DEFAULT_MAX_STEPS


def _defaults_of(fn) -> dict:
    return {
        k: p.default
        for k, p in inspect.signature(fn).parameters.items()
        if p.default is not inspect.Parameter.empty
    }


def test_option_defaults_are_the_library_defaults():
    from escape_jax._workflows.study import run_study
    from escape_jax.cli import build_parser

    def parsed(*argv):
        return vars(build_parser().parse_args(list(argv)))

    solve = _defaults_of(ej.solve)
    args = parsed("solve", "--a", "1", "--r0", "1")
    assert (args["rtol"], args["atol"]) == (solve["rtol"], solve["atol"])
    args = parsed("sweep")
    fields = ej.Sweep.__dataclass_fields__
    assert args["rtol"] == fields["rtol"].default and args["atol"] == fields["atol"].default
    assert args["chunk_size"] == fields["chunk_size"].default
    args = parsed("boundary", "--quantity", "path", "--tol", "0.1")
    assert args["rtol"] == solve["rtol"]
    assert args["eps_min"] == _defaults_of(ej.applicability)["eps_range"][0]
    study = _defaults_of(run_study)
    args = parsed("study")
    assert (args["a_points"], args["grid_points"], args["eps_min"]) == (
        study["a_points"],
        study["grid_points"],
        study["boundary_eps_min"],
    )
    fit = _defaults_of(ej.fit_corrections)
    args = parsed("fit")
    assert (args["eps_min"], args["eps_max"]) == fit["eps_range"]
    for k in ("degree", "ripple_degree", "samples", "holdout", "steps", "seed"):
        assert args[k] == fit[k], k
    assert args["optimizer"] == "lbfgs"  # fit_corrections' default optimizer


def test_version(capsys):
    with pytest.raises(SystemExit) as exit:
        main(["--version"])
    assert exit.value.code == 0
    assert capsys.readouterr().out == f"escape-jax {ej.__version__}\n"


def test_boundary_reads_its_input_before_searching(capsys, monkeypatch):
    import escape_jax._workflows.boundary as boundary

    def must_not_run(*args, **kwargs):
        raise AssertionError("the search ran before --r0 was read")

    monkeypatch.setattr(boundary, "applicability", must_not_run)
    assert main(["boundary", "--quantity", "delta_v", "--tol", "0.05", "--r0", "abc"]) == 2
    assert "r0: cannot read 'abc' as a number" in capsys.readouterr().err


def test_accuracy_flag_on_solve_and_sweep(capsys, tmp_path):
    out = run_json(
        capsys, "solve", "--a", "0.01", "--r0", "1", "--mu", "1", "--accuracy", "1e-9", "--json"
    )
    assert out["numeric"]["radius"] == float(ej.solve(0.01, 1.0, 1.0, accuracy=1e-9).radius)
    assert out["settings"]["accuracy"] == 1e-9
    csv_out = tmp_path / "s.csv"
    argv = ["sweep", "--a-lin", "0.01", "0.02", "2", "--r0-lin", "1", "1", "1", "--mu", "1"]
    argv += ["--accuracy", "1e-9", "--out", str(csv_out), "--no-netcdf", "--json"]
    assert run_json(capsys, *argv)["ok"] == 2
    rows = csv_out.read_text().splitlines()
    radius = rows[0].split(",").index("radius [m]")
    expected = ej.solve(np.array([0.01, 0.02]), 1.0, 1.0, accuracy=1e-9).radius
    assert [float(r.split(",")[radius]) for r in rows[1:]] == list(np.asarray(expected))
    argv = [
        "solve",
        "--a",
        "0.01",
        "--r0",
        "1",
        "--mu",
        "1",
        "--accuracy",
        "1e-9",
        "--rtol",
        "1e-10",
    ]
    assert main(argv) == 2
    assert "give accuracy or rtol/atol, not both" in capsys.readouterr().err


def test_design_quantities_and_target_units_are_designs():
    # The parser cannot import escape_jax._workflows.design (it loads JAX): its choices
    # and the units of the target, taken from the fields table, must be design's.
    from escape_jax._core.fields import field
    from escape_jax._io.units import output_units
    from escape_jax._workflows.design import DESIGN_QUANTITIES, TARGET_UNITS
    from escape_jax.cli import build_parser

    commands = next(a for a in build_parser()._actions if a.dest == "command")
    quantity = next(a for a in commands.choices["design"]._actions if a.dest == "quantity")
    assert sorted(quantity.choices) == sorted(DESIGN_QUANTITIES) == sorted(TARGET_UNITS)
    for q in DESIGN_QUANTITIES:
        assert field(q).unit == TARGET_UNITS[q], q
        assert TARGET_UNITS[q] == "1" or output_units(q)[TARGET_UNITS[q]] == 1.0, q
    assert output_units("time") == {"s": 1.0, "min": 60.0, "h": 3600.0, "d": 86400.0}
    assert output_units("propellant_fraction") == {"%": 0.01}
    assert output_units("revolutions") == {}


@pytest.mark.parametrize(
    "argv",
    [
        ["solve", "--a", "1e-3"],
        ["solve", "--a", "1e-3", "--r0", "1", "--ecc", "30%"],
        ["solve", "--a", "1e-3", "--thrust", "1N", "--r0", "1"],
        ["design", "--quantity", "speed", "--target", "1"],
        ["fit", "--degree", "three"],
        ["nope"],
        # Issue 24: an OverflowError traceback inside JAX, and study's figures left behind.
        ["solve", "--a", "1", "--r0", "1", "--max-steps", "99999999999999999999"],
        ["sweep", "--max-steps", "9223372036854775808"],
        ["study", "--real-points", "0"],
        ["study", "--a-points", "1"],
        ["study", "--grid-points", "-3"],
        ["study", "--eps-min", "nan"],
    ],
)
def test_argument_errors_do_not_import_jax(argv):
    code = (
        "import sys\n"
        "from escape_jax.cli import main\n"
        "try:\n"
        "    sys.exit(main(sys.argv[1:]))\n"
        "finally:\n"
        "    heavy = sorted(m for m in sys.modules if m.split('.')[0] in ('jax', 'numpy'))\n"
        "    print('heavy:', *heavy, file=sys.stderr)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code, *argv], capture_output=True, text=True)
    assert proc.returncode == 2
    error, heavy = proc.stderr.splitlines()
    assert error.startswith("escape-jax") and ": error: " in error
    assert heavy == "heavy:"


GTO = ["--thrust", "0.2N", "--mass", "500kg", "--isp", "1600s"]
RP, RA = 6678e3, 42164e3


@pytest.mark.parametrize("start", ["perigee", "apogee"])
def test_apsides_and_c3_give_the_numbers_of_r0_ecc_and_v_inf(capsys, start):
    apsides = ["--perigee", "6678km", "--apogee", "42164km", "--c3", "1km^2/s^2"]
    if start == "apogee":
        apsides += ["--start", "apogee"]
    new = run_json(capsys, "solve", *GTO, *apsides, "--json")
    # The exact eccentricity, and the start point's radius and true anomaly.
    e = (RA - RP) / (RA + RP)
    r0, nu = (RP, 0.0) if start == "perigee" else (RA, np.pi)
    old = ["--r0", f"{r0!r}", "--ecc", f"{e!r}", "--true-anomaly", f"{nu!r}", "--v-inf", "1km/s"]
    before = run_json(capsys, "solve", *GTO, *old, "--json")
    for key in ("eps", "numeric", "num_steps", "battin", "corrected", "settings"):
        assert new[key] == before[key], key
    assert new["inputs"]["eccentricity"] == e and new["c3"] == 1e6
    assert new["settings"]["formulation"] == "energy"  # the generalised problem's
    # Vis-viva at the start point, a = (rp + ra)/2.
    v = np.sqrt(ej.MU_EARTH * (2 / r0 - 2 / (RP + RA)))
    np.testing.assert_allclose(new["start_orbit"]["start_speed"], v, rtol=1e-14)
    np.testing.assert_allclose([new["start_orbit"][k] for k in ("perigee", "apogee")], [RP, RA])
    # The end point (1.6 million km) lies beyond Earth's sphere of influence.
    assert new["sphere_of_influence"] == ej.sphere_of_influence("earth")
    assert new["numeric"]["radius"] > new["sphere_of_influence"]
    assert new["beyond_sphere_of_influence"] is True
    if start == "perigee":
        assert main(["solve", *GTO, *apsides]) == 0
        text = capsys.readouterr().out
        assert f"start speed {v:,.3f} m/s" in text and "perigee 6,678 km x apogee 42,164 km" in text
        assert "time to C3 = 1 km^2/s^2" in text and "time to escape" not in text
        assert "n/a" not in text and "Battin" not in text  # only the columns that apply
        assert "sphere of influence (Laplace radius) is 924,649.21 km" in text
        assert "lies beyond it" in text


def test_seed_table_and_json_say_arc_length_and_within(capsys):
    out = run_json(capsys, "solve", "--a", "0.005", "--r0", "7000km", "--json")
    assert out["settings"]["formulation"] == "arc-length"
    assert out["beyond_sphere_of_influence"] is False and out["c3"] == 0.0
    assert out["start_orbit"]["start_speed"] == np.sqrt(ej.MU_EARTH / 7e6)  # circular
    assert main(["solve", "--a", "0.005", "--r0", "7000km"]) == 0
    text = capsys.readouterr().out
    assert "Battin" in text and "corrected" in text and "lies within it" in text
    assert "to escape: zero energy" in text
    # Altitudes above the mean radius: a circle 628.9916 km up is r0 = 7000 km.
    h = f"{7e6 - ej.RADII['earth']!r}"
    alt = ["--perigee-altitude", h, "--apogee-altitude", h]
    same = run_json(capsys, "solve", "--a", "0.005", *alt, "--json")
    assert same["numeric"] == out["numeric"]


def test_infinite_exhaust_velocity_is_the_default(capsys):
    base = ["solve", "--a", "0.01", "--r0", "1", "--mu", "1", "--json"]
    default = run_json(capsys, *base)
    for text in ("inf", "inf m/s", "+inf"):
        out = run_json(capsys, *base, "--exhaust-velocity", text)
        assert out["numeric"] == default["numeric"] and out["inputs"]["exhaust_velocity"] is None


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--r0", "6678km", "--ecc", "30%"], "eccentricity is a pure number and takes no unit"),
        (["--ecc", "0.7", "--perigee", "6678km", "--apogee", "42164km"], "--ecc with --perigee"),
        (["--r0", "7000km", "--apogee", "42164km"], "give --r0/--ecc or the apsides, not both"),
        (["--perigee", "42164km", "--apogee", "6678km"], "perigee must not be above the apogee"),
        (["--perigee", "6000km", "--apogee", "42164km"], "6,000 km from the centre (altitude"),
        (["--perigee", "6678km"], "the orbit needs its apogee too: --apogee"),
        (["--r0", "7000km", "--start", "apogee"], "--start apogee needs the orbit's --perigee"),
        (
            ["--perigee", "6678km", "--apogee", "42164km", "--start", "apogee"]
            + ["--true-anomaly", "1"],
            "give --start or --true-anomaly, not both",
        ),
        (["--perigee-altitude", "300km", "--apogee", "8e6", "--mu", "1e14"], "no known body's"),
        (["--r0", "7000km", "--c3", "-1km^2/s^2"], "c3 must be non-negative and finite"),
        (["--r0", "7000km", "--c3", "1km/s"], "c3: unknown unit 'km/s'"),
        ([], "the initial orbit is needed: --r0 (with --ecc), or --perigee and --apogee"),
    ],
)
def test_orbit_and_target_refusals(capsys, argv, message):
    assert main(["solve", "--a", "1e-3", *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


@pytest.mark.parametrize("argv", [["--thrust", "0.2N"], ["--mass", "500kg"]])
def test_half_a_spacecraft_is_refused(capsys, argv):
    for command in (["solve", "--r0", "7000km"], ["design", "--quantity", "time"]):
        if command[0] == "design":
            command = [*command, "--target", "30d", "--r0", "7000km", "--solve-for", "r0"]
            command.remove("--r0"), command.remove("7000km")
        assert main([*command, *argv]) == 2
        err = capsys.readouterr().err
        assert "needs --" in err and "thrust acceleration is thrust/mass" in err


def test_c3_and_v_inf_are_exclusive():
    with pytest.raises(SystemExit) as exit:
        main(["solve", "--a", "1e-3", "--r0", "1", "--v-inf", "1", "--c3", "1"])
    assert exit.value.code == 2


# ---- units: case-sensitive, every unit the help admits ----------------------------

# (option, unit, the SI value of "5<unit>", the solve input it sets): every unit that the
# options' help admits, with its factor written out here, not taken from the tables.
HELP_UNITS = [
    ("--a", "m/s^2", 5.0, "a"),
    ("--a", "m/s2", 5.0, "a"),
    ("--a", "mm/s^2", 5e-3, "a"),
    ("--a", "mm/s2", 5e-3, "a"),
    ("--thrust", "N", 5.0, "a"),  # with --mass 1kg
    ("--thrust", "mN", 5e-3, "a"),
    ("--mass", "kg", 1 / 5.0, "a"),  # with --thrust 1N
    ("--r0", "m", 5.0, "r0"),
    ("--r0", "km", 5e3, "r0"),
    ("--r0", "au", 5 * 1.495978707e11, "r0"),
    ("--mu", "m^3/s^2", 5.0, "mu"),
    ("--mu", "m3/s2", 5.0, "mu"),
    ("--mu", "km^3/s^2", 5e9, "mu"),
    ("--mu", "km3/s2", 5e9, "mu"),
    ("--exhaust-velocity", "m/s", 5.0, "exhaust_velocity"),
    ("--exhaust-velocity", "km/s", 5e3, "exhaust_velocity"),
    ("--isp", "s", 5 * 9.80665, "exhaust_velocity"),
    ("--v-inf", "m/s", 5.0, "v_inf"),
    ("--v-inf", "km/s", 5e3, "v_inf"),
    ("--true-anomaly", "rad", 5.0, "true_anomaly"),
    ("--true-anomaly", "deg", 5 * np.pi / 180, "true_anomaly"),
]


class _Stop(Exception):
    pass


def solve_inputs(monkeypatch, capsys, option, text):
    """What `escape-jax solve` passes to the solver for `option text` (not solving), or
    the exit code and stderr when it refuses."""
    import escape_jax._workflows.compare as compare

    given = {"--a": "1", "--r0": "1", "--mu": "1"}
    if option == "--thrust":
        given = {"--mass": "1kg", **given}
        del given["--a"]
    if option == "--mass":
        given = {"--thrust": "1N", **given}
        del given["--a"]
    given[option] = text
    seen = {}

    def capture(a, r0, mu, **kwargs):
        seen.update(a=a, r0=r0, mu=mu, **kwargs)
        raise _Stop

    monkeypatch.setattr(compare, "compare", capture)
    argv = ["solve", *(x for kv in given.items() for x in kv)]
    try:
        code = main(argv)
    except _Stop:
        return seen
    return code, capsys.readouterr().err


def case_variants(unit):
    """Every spelling of `unit` with the case of some of its letters changed."""
    letters = [i for i, c in enumerate(unit) if c.isalpha()]
    for mask in range(1, 2 ** len(letters)):
        chars = list(unit)
        for bit, i in enumerate(letters):
            if mask >> bit & 1:
                chars[i] = chars[i].swapcase()
        yield "".join(chars)


@pytest.mark.parametrize("option, unit, si, key", HELP_UNITS)
def test_units_are_case_sensitive(monkeypatch, capsys, option, unit, si, key):
    # As typed, the unit gives its SI value (to the last bit: one multiplication).
    for space in ("", " "):
        seen = solve_inputs(monkeypatch, capsys, option, f"5{space}{unit}")
        assert seen[key] == si, (option, unit, seen)
    # With any letter's case changed it is another unit (M mega, m milli) or none:
    # refused, named as typed, never read as the unit of the other case.
    for variant in case_variants(unit):
        code, err = solve_inputs(monkeypatch, capsys, option, f"5{variant}")
        assert code == 2 and f"unknown unit {variant!r} in '5{variant}'" in err, (variant, err)
        assert err.count("\n") == 1


def test_thrust_in_meganewton_is_not_millinewton(capsys):
    # Issue 24: 2e-7MN was read as 2e-7 mN (1e9 times too small a thrust).
    argv = ["solve", "--mass", "1kg", "--r0", "1", "--mu", "1", "--json"]
    out = run_json(capsys, *argv, "--thrust", "10mN")
    assert out["inputs"]["a"] == 0.01 and out["eps"] == 0.01  # a = 10 mN / 1 kg
    assert main([*argv, "--thrust", "10MN"]) == 2
    err = capsys.readouterr().err
    assert "thrust: unknown unit 'MN' in '10MN'; use one of N, mN" in err
    assert "case-sensitive" in err
    assert main(["solve", "--a", "0.005", "--r0", "7Mm"]) == 2
    assert "r0: unknown unit 'Mm' in '7Mm'; use one of m, km, au" in capsys.readouterr().err


# ---- bad arguments refused before any work: study, max_steps, devices, the platform --


def test_study_checks_every_argument_before_any_work(tmp_path, capsys, monkeypatch):
    import escape_jax._workflows.study as study

    def must_not_run(*args, **kwargs):
        raise AssertionError("the study started before its arguments were checked")

    monkeypatch.setattr(study, "seed_case", must_not_run)
    out = tmp_path / "st"
    for option, value, message in [
        ("--real-points", "0", "argument --real-points: must be an integer of at least 2"),
        ("--a-points", "two", "argument --a-points: must be an integer of at least 2"),
        ("--grid-points", "1", "argument --grid-points: must be an integer of at least 2"),
        ("--eps-min", "0", "argument --eps-min: must be a positive finite number, got '0'"),
        ("--eps-min", "0.3", "boundary_eps_min must be a number in (0, 1/sqrt(20) = 0.223607)"),
        # 1e-16 needs about 1e9 steps (the multi-revolution engine's estimate).
        ("--eps-min", "1e-16", "boundary_eps_min=1e-16 needs about 1,000,"),
    ]:
        try:
            code = main(["study", "--out", str(out), option, value, "--no-progress"])
        except SystemExit as exc:  # argparse
            code = exc.code
        err = capsys.readouterr().err
        assert code == 2 and message in err and err.count("\n") == 1, (option, value, err)
        assert not out.exists(), (option, value)  # nothing written, not even the folder
    # The library refuses them too, naming the argument and its value.
    for kwargs, message in [
        ({"real_points": 0}, "real_points must be an integer of at least 2"),
        ({"a_points": 2.5}, "a_points must be an integer of at least 2"),
        ({"grid_points": True}, "grid_points must be an integer of at least 2"),
        ({"points_per_decade": 0}, "points_per_decade must be an integer of at least 1"),
        ({"boundary_eps_min": 0.0}, "got boundary_eps_min=0.0"),
        ({"fmt": "docx"}, "fmt must be one of "),
    ]:
        with pytest.raises(ValueError, match=message.replace("(", r"\(")):
            study.run_study(out, progress=False, **kwargs)
        assert not out.exists()
    out.write_text("")
    with pytest.raises(ValueError, match=f"out {out}: is not a folder"):
        study.run_study(out, progress=False)


def test_max_steps_beyond_int64_and_no_devices_are_refused(capsys):
    # 2^63 - 1 is the largest step budget JAX takes (int64); it solves as any other.
    r = ej.solve(0.01, 1.0, 1.0, max_steps=2**63 - 1)
    assert float(r.radius) == float(ej.solve(0.01, 1.0, 1.0).radius)
    with pytest.raises(
        ValueError,
        match=rf"max_steps must be a positive integer below 2\^63, got max_steps={2**63}",
    ):
        ej.solve(0.01, 1.0, 1.0, max_steps=2**63)
    argv = ["solve", "--a", "0.01", "--r0", "1", "--mu", "1", "--max-steps", str(2**63)]
    with pytest.raises(SystemExit) as exit:
        main(argv)
    assert exit.value.code == 2
    assert capsys.readouterr().err == (
        f"escape-jax solve: error: argument --max-steps: must be at most 2^63 - 1, got {2**63}"
        " (see escape-jax solve --help)\n"
    )
    for devices in ([], ()):
        with pytest.raises(ValueError, match=r"devices must hold at least one JAX device"):
            ej.solve(0.01, 1.0, 1.0, devices=devices)


def test_a_platform_without_its_device_is_explained():
    # JAX_PLATFORMS=cuda where JAX sees no NVIDIA GPU: JAX fails a bare assert. Whether
    # this machine has one or not, JAX is told it has none.
    code = (
        "import sys\n"
        "import jax._src.hardware_utils as hardware\n"
        "hardware.has_visible_nvidia_gpu = lambda: False\n"
        "from escape_jax.cli import main\n"
        "sys.exit(main(sys.argv[1:]))\n"
    )
    argv = ["solve", "--a", "0.01", "--r0", "1", "--mu", "1"]
    env = {**os.environ, "JAX_PLATFORMS": "cuda"}
    proc = subprocess.run(
        [sys.executable, "-c", code, *argv], capture_output=True, text=True, env=env, timeout=300
    )
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.startswith(
        "escape-jax solve: error: JAX cannot start the platform JAX_PLATFORMS='cuda': this "
        "machine has no such device, or its JAX plugin is not installed"
    ), proc.stderr
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert "JAX_PLATFORMS=cpu" in proc.stderr
