"""`tactloc` on real files: help, version, `shape check` text and JSON, errors and exit codes."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from tactloc import __version__
from tactloc.cli import main
from tests.cli import run, run_process
from tests.conftest import SHAPES, shape_paths


def test_help_and_version_do_not_import_scipy() -> None:
    code = (
        "import sys\n"
        "from click.testing import CliRunner\n"
        "from tactloc.cli import main\n"
        "r = CliRunner().invoke(main, ['--help'])\n"
        "assert r.exit_code == 0, r.output\n"
        "r = CliRunner().invoke(main, ['shape', 'check', '--help'])\n"
        "assert r.exit_code == 0, r.output\n"
        "print('scipy' in sys.modules, 'numpy' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]


def test_version() -> None:
    result = CliRunner().invoke(main, ["--version"])
    assert result.exit_code == 0
    assert __version__ in result.output


def test_shape_check_every_bundled_shape() -> None:
    result = run("shape", "check", *map(str, shape_paths()))
    assert result.returncode == 0, result.stderr
    for path in shape_paths():
        assert f"{path}: {path.stem} (" in result.stdout
    assert "perimeter 255.269989 mm" in result.stdout  # the ellipse, by the elliptic integral


def test_shape_check_json_lines() -> None:
    paths = [SHAPES / "kidney.yaml", SHAPES / "ellipse.yaml"]
    result = run("shape", "check", "--json", *map(str, paths))
    assert result.returncode == 0, result.stderr
    docs = [json.loads(line) for line in result.stdout.splitlines()]
    assert [d["name"] for d in docs] == ["kidney", "ellipse"]
    kidney, ellipse = docs
    assert set(kidney) >= {
        "kind", "tactloc_version", "name", "file", "sha256", "perimeter", "curvature_min",
        "curvature_max", "min_concave_radius", "max_finger_radius", "inflections", "vertices",
    }  # fmt: skip
    assert kidney["kind"] == "shape"
    assert kidney["tactloc_version"] == __version__
    assert len(kidney["inflections"]) == 2
    assert kidney["min_concave_radius"] > 0
    assert ellipse["min_concave_radius"] is None
    assert ellipse["max_finger_radius"] is None
    assert len(ellipse["vertices"]) == 4


def test_shape_check_reports_every_file_then_fails(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("curve: {type: ellipse, a: 1}\n")
    result = run(
        "shape", "check", str(bad), str(SHAPES / "ellipse.yaml"), str(tmp_path / "gone.yaml")
    )
    assert result.returncode == 1
    lines = result.stderr.strip().splitlines()
    assert lines == [
        f"Error: {bad}: missing field `curve.b` (required by type ellipse)",
        f"Error: {tmp_path / 'gone.yaml'}: no such shape file",
    ]
    assert "ellipse (ellipse)" in result.stdout
    assert "Traceback" not in result.stderr


def test_debug_shows_the_traceback(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("curve: {type: ellipse, a: 1}\n")
    result = run_process("--debug", "shape", "check", str(bad))  # the traceback reaches stderr
    assert result.returncode == 1
    assert "Traceback" in result.stderr
    assert "ShapeError" in result.stderr


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["shape", "check"], "Missing argument 'FILES...'"),
        (["shape", "check", "x.yaml", "--resolution", "3"], "Invalid value for '--resolution'"),
        (["nonsense"], "No such command 'nonsense'"),
    ],
)
def test_usage_errors_exit_2(args: list[str], message: str) -> None:
    result = run(*args)
    assert result.returncode == 2
    assert message in result.stderr
