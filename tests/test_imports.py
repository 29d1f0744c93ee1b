"""What `import escape_jax` costs and promises: no JAX or NumPy until a name needs them,
64-bit floats for the whole process however JAX is loaded, and an `escape-jax --help` /
`--version` that never imports JAX. Each check runs in a fresh interpreter (this one has
JAX loaded already)."""

import ast
import importlib
import inspect
import os
import subprocess
import sys
import textwrap

import pytest

import escape_jax as ej


def run_python(code: str, env: dict | None = None, args=()) -> subprocess.CompletedProcess:
    environ = {k: v for k, v in os.environ.items() if k != "JAX_ENABLE_X64"}
    environ.update(env or {})
    proc = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code), *args],
        capture_output=True,
        text=True,
        env=environ,
    )
    assert "Traceback" not in proc.stderr, proc.stderr
    return proc


HEAVY = ("jax", "jaxlib", "numpy", "diffrax", "equinox", "optax")


def test_import_escape_jax_imports_no_jax_numpy_or_diffrax():
    proc = run_python(
        """
        import sys
        import escape_jax
        print(escape_jax.__version__)
        print(*sorted(m for m in sys.modules if m.split(".")[0] in HEAVY))
        """.replace("HEAVY", repr(HEAVY))
    )
    version, heavy = proc.stdout.splitlines()
    assert version == ej.__version__
    assert heavy == ""


@pytest.mark.parametrize(
    "argv, expected",
    [
        (["--version"], f"escape-jax {ej.__version__}\n"),
        (["--help"], "usage: escape-jax [-h] [--version]"),
        (["fit", "--help"], "--write-default"),
    ],
)
def test_help_and_version_do_not_import_jax(argv, expected):
    # As the console script does: import escape_jax.cli, call main(); argparse exits.
    proc = run_python(
        """
        import sys
        from escape_jax.cli import main
        try:
            main()
        finally:
            heavy = sorted(m for m in sys.modules if m.split(".")[0] in HEAVY)
            print("heavy:", *heavy, file=sys.stderr)
        """.replace("HEAVY", repr(HEAVY)),
        args=argv,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith(expected) if argv == ["--version"] else expected in proc.stdout
    assert proc.stderr.strip() == "heavy:"


def test_python_m_escape_jax_cli_version():
    proc = subprocess.run(
        [sys.executable, "-X", "importtime", "-m", "escape_jax.cli", "--version"],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0
    assert proc.stdout == f"escape-jax {ej.__version__}\n"
    imported = {line.split("|")[-1].strip() for line in proc.stderr.splitlines()}
    assert "escape_jax" in imported
    assert not imported & set(HEAVY)


def test_x64_when_jax_is_imported_after_escape_jax():
    proc = run_python(
        """
        import escape_jax
        import jax.numpy as jnp
        print(jnp.ones(1).dtype, jnp.asarray(1.5).dtype)
        """
    )
    assert proc.stdout.split() == ["float64", "float64"]


def test_x64_when_jax_is_imported_before_escape_jax():
    proc = run_python(
        """
        import jax
        import jax.numpy as jnp
        assert jnp.ones(1).dtype == jnp.float32
        import escape_jax
        print(jnp.ones(1).dtype)
        """
    )
    assert proc.stdout.split() == ["float64"]


def test_results_are_float64():
    proc = run_python(
        """
        import escape_jax
        r = escape_jax.solve(0.01, 1.0, 1.0)
        b = escape_jax.battin([0.001, 0.01], 1.0, 1.0)
        print(*(getattr(r, q).dtype for q in escape_jax.FIELDS), b.radius.dtype)
        """
    )
    assert set(proc.stdout.split()) == {"float64"}


@pytest.mark.parametrize("value", ["0", "false", "off"])
def test_jax_enable_x64_false_is_refused_not_float32(value):
    proc = run_python(
        """
        import escape_jax
        try:
            r = escape_jax.solve(0.01, 1.0, 1.0)
        except RuntimeError as exc:
            print("refused:", exc)
        else:
            print("computed in", r.radius.dtype)
        """,
        env={"JAX_ENABLE_X64": value},
    )
    assert proc.stdout.startswith("refused: escape_jax computes in float64"), proc.stdout
    assert "64-bit floats are disabled" in proc.stdout
    assert f"JAX_ENABLE_X64={value}" in proc.stdout


def test_jax_enable_x64_set_by_the_user_is_kept():
    proc = run_python(
        """
        import os
        import escape_jax
        print(os.environ["JAX_ENABLE_X64"])
        """,
        env={"JAX_ENABLE_X64": "true"},
    )
    assert proc.stdout.strip() == "true"


def test_every_public_name_loads_lazily_from_its_module():
    assert ej.__all__ == [*ej._MODULES, "__version__"]
    for name, module in ej._MODULES.items():
        value = getattr(importlib.import_module(f"escape_jax.{module}"), name)
        assert getattr(ej, name) is value, name
        assert name in dir(ej)
    namespace = {}
    exec("from escape_jax import *", namespace)
    assert namespace["solve"] is ej.solve and namespace["__version__"] == ej.__version__
    with pytest.raises(AttributeError, match="module 'escape_jax' has no attribute 'nope'"):
        ej.nope


def test_the_public_names_are_those_of_before():
    assert set(ej.__all__) == {
        *("battin", "EPS_BATTIN_MAX", "BODIES", "body_mu", "body_radius", "MU_EARTH"),
        *("RADII", "Applicability", "applicability", "applicability_table", "Crossing"),
        *("compare", "Comparison", "AbstractEngine", "Vern9", "tolerance_for_accuracy"),
        *("corrected", "Corrections", "default_corrections", "fit_corrections", "FitResult"),
        *("as_si", "SI_UNITS", "AbstractFormulation", "ArcLength", "Cartesian"),
        *("EscapeResult", "FIELDS", "QUANTITIES", "relative_error", "Status"),
        *("DEFAULT_MAX_STEPS", "EscapeSolveError", "estimated_revolutions"),
        *("estimated_steps", "solve", "run_sweep", "Sweep", "trajectory", "__version__"),
        *("design", "DesignResult", "sensitivities", "Sensitivities", "fit_model", "ModelFit"),
        *("KappaCorrections", "default_kappa_corrections", "fit_kappa_corrections"),
        "KappaFitResult",
        # Added with the one design: the problem description, the energy formulation and
        # the adapter for an engine of the seed's case alone.
        *("Problem", "Energy", "EpsEngine"),
        # The steering laws.
        *("AbstractSteering", "Tangential", "Circumferential", "Radial", "FixedAngle"),
        # The throttle laws.
        *("AbstractThrottle", "Continuous", "PerigeeArcs"),
        # The engineer's inputs: an orbit by its apsides, and the sphere of influence.
        *("Orbit", "sphere_of_influence"),
        # The propellant-time trade of perigee arcs.
        *("tradeoff", "Tradeoff", "TradeFront"),
    }


def test_defaults_are_shared_by_the_library_and_its_modules():
    from escape_jax import _solve
    from escape_jax._core import defaults as _defaults
    from escape_jax._workflows import fit as _fit, sweep as _sweep

    assert ej.DEFAULT_MAX_STEPS == _solve.DEFAULT_MAX_STEPS == _defaults.DEFAULT_MAX_STEPS
    assert _solve.DEFAULT_RTOL == _solve.DEFAULT_ATOL == 1e-13
    assert _solve.MIN_TOL == _defaults.MIN_TOL
    assert _solve.DEFAULT_BUCKET_SIZE is _defaults.DEFAULT_BUCKET_SIZE
    assert _fit.DEFAULT_RANGE == _defaults.DEFAULT_FIT_RANGE
    assert _defaults.DEFAULT_KAPPA_FIT_EPS_RANGE == (1e-5, 0.1)
    assert _defaults.DEFAULT_KAPPA_FIT_KAPPA_RANGE == (0.0, 2.0)
    assert _sweep.Sweep.__dataclass_fields__["chunk_size"].default == 2048
    # _defaults imports nothing: the parser reads it without loading JAX.
    tree = ast.parse(inspect.getsource(_defaults))
    assert not [n for n in ast.walk(tree) if isinstance(n, ast.Import | ast.ImportFrom)]


def test_no_module_imports_another_modules_private_names():
    # The layers themselves are import-linter's contracts (pyproject.toml, `make test`);
    # this is the rule beside them: between the package's modules only public names
    # travel (a module's underscore names are its own). `_x64` is imported for its side
    # effect of switching JAX to 64-bit floats.
    import ast
    import pathlib

    root = pathlib.Path(ej.__file__).parent
    found = []
    for path in root.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level > 0:
                for alias in node.names:
                    private = alias.name.startswith("_") and not alias.name.startswith("__")
                    if private and alias.asname != "_x64":
                        module = "." * node.level + (node.module or "")
                        found.append(f"{path.relative_to(root)}: from {module} import {alias.name}")
    assert found == []
