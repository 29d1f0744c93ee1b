"""Where the correction coefficients come from: the shipped file stays read-only;
`escape-jax fit --write-default` writes $ESCAPE_JAX_CORRECTIONS or the user data file, and
`default_corrections()` reads that, else the shipped one."""

import json
import os
import subprocess
import sys
from importlib import resources

import numpy as np
import pytest

import escape_jax as ej
from escape_jax._workflows.corrections import user_corrections_path
from escape_jax.cli import main


SHIPPED = resources.files("escape_jax").joinpath("corrections.json")
TINY_FIT = (
    *("fit", "--samples", "40", "--holdout", "20", "--steps", "2"),
    *("--degree", "2", "--ripple-degree", "2", "--eps-min", "1e-3", "--write-default"),
)


def coefficients(c: ej.Corrections) -> dict:
    return c.to_json()


@pytest.fixture
def corrections_env(tmp_path, monkeypatch):
    path = tmp_path / "mine" / "corrections.json"
    monkeypatch.setenv("ESCAPE_JAX_CORRECTIONS", str(path))
    return path


def test_write_default_writes_the_named_file_not_the_package(corrections_env, capsys):
    shipped = SHIPPED.read_bytes()
    assert main(list(TINY_FIT)) == 0
    assert f"wrote {corrections_env}" in capsys.readouterr().out
    assert SHIPPED.read_bytes() == shipped
    written = json.loads(corrections_env.read_text())
    assert written["settings"]["samples"] == 40 and written["settings"]["degree"] == 2
    assert [p.name for p in corrections_env.parent.iterdir()] == ["corrections.json"]

    # This process reads it too (the file changed, so it is read again) ...
    mine = coefficients(ej.default_corrections())
    assert mine == written["coefficients"] != json.loads(shipped)["coefficients"]
    # ... and so does a fresh one, through the environment variable alone.
    proc = subprocess.run(
        [
            sys.executable,
            "-c",
            "import json, escape_jax as ej; print(json.dumps(ej.default_corrections().to_json()))",
        ],
        capture_output=True,
        text=True,
        env=os.environ,
    )
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout) == written["coefficients"]
    eps = np.array([2e-3, 1e-2])
    fresh = ej.Corrections.from_json(written["coefficients"])
    np.testing.assert_array_equal(
        ej.corrected(eps, 1.0, 1.0).radius, ej.corrected(eps, 1.0, 1.0, fresh).radius
    )


def test_a_named_file_that_is_missing_is_an_error(corrections_env, capsys):
    with pytest.raises(FileNotFoundError, match="ESCAPE_JAX_CORRECTIONS names no file"):
        ej.default_corrections()
    assert main(["solve", "--a", "0.01", "--r0", "1", "--mu", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(corrections_env) in err


@pytest.mark.parametrize("content", ["{}", '{"coefficients": {}}', "not json"])
def test_a_malformed_file_is_a_one_line_error(corrections_env, capsys, content):
    corrections_env.parent.mkdir(parents=True)
    corrections_env.write_text(content)
    with pytest.raises(ValueError, match="is not an escape_jax corrections file"):
        ej.default_corrections()
    assert main(["solve", "--a", "0.01", "--r0", "1", "--mu", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not an escape_jax corrections file" in err


@pytest.mark.skipif(sys.platform != "linux", reason="XDG_DATA_HOME is the Linux convention")
def test_the_user_data_file_is_used_when_it_exists(tmp_path, monkeypatch):
    monkeypatch.delenv("ESCAPE_JAX_CORRECTIONS", raising=False)
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path))
    path = tmp_path / "escape_jax" / "corrections.json"
    assert user_corrections_path() == path
    shipped = json.loads(SHIPPED.read_text())
    assert coefficients(ej.default_corrections()) == shipped["coefficients"]  # no user file

    from escape_jax._workflows.corrections import save_user_corrections

    mine = json.loads(SHIPPED.read_text())
    mine["coefficients"]["phase"][0] += 1.0
    assert save_user_corrections(mine) == path
    assert coefficients(ej.default_corrections()) == mine["coefficients"]
    path.unlink()
    assert coefficients(ej.default_corrections()) == shipped["coefficients"]


def test_fit_output_that_cannot_be_written_fails_before_fitting(tmp_path, capsys, monkeypatch):
    import escape_jax._workflows.fit as fit

    def never(*args, **kwargs):
        raise AssertionError("the fit ran although its output cannot be written")

    monkeypatch.setattr(fit, "fit_corrections", never)
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert main([*TINY_FIT[:-1], "--out", str(blocker / "c.json")]) == 2
    assert "cannot write in the folder" in capsys.readouterr().err
