"""`tactloc plot`: figures render headlessly; a clear message without matplotlib."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from tactloc.errors import TactlocError
from tests.cli import run
from tests.conftest import SAMPLE_LOGS, SHAPES

PNG = b"\x89PNG\r\n\x1a\n"


def test_shape_with_localization_and_plan(tmp_path: Path) -> None:
    log = SAMPLE_LOGS / "two-finger-kidney-noisy.mcap"
    shape = SHAPES / "kidney.yaml"
    loc, plan = tmp_path / "loc.json", tmp_path / "plan.json"
    assert run("localize", str(log), "--shape", str(shape), "-o", str(loc)).returncode == 0
    assert run("plan-grasp", str(loc), "--shape", str(shape), "-o", str(plan)).returncode == 0
    for name, extra in (
        ("loc.png", [str(loc)]),
        ("plan.png", [str(plan)]),
        ("both.svg", [str(loc), str(plan)]),
        ("bare.pdf", []),
    ):
        out = tmp_path / name
        r = run("plot", str(shape), *extra, "-o", str(out))
        assert r.returncode == 0, r.stderr
        data = out.read_bytes()
        assert len(data) > 10_000
        if name.endswith(".png"):
            assert data.startswith(PNG)
        elif name.endswith(".svg"):
            assert b"<svg" in data[:2000]
        else:
            assert data.startswith(b"%PDF")


def test_log_recording(tmp_path: Path) -> None:
    out = tmp_path / "log.png"
    r = run("plot", str(SAMPLE_LOGS / "one-finger-clover-wrapped.mcap"), "-o", str(out))
    assert r.returncode == 0, r.stderr
    assert out.read_bytes().startswith(PNG)


def test_plot_errors(tmp_path: Path) -> None:
    r = run("plot", str(SHAPES / "kidney.yaml"), "-o", str(tmp_path / "x.gif"))
    assert r.returncode == 1
    assert "unknown figure format 'gif'; name the file .png, .svg or .pdf" in r.stderr
    loc = tmp_path / "loc.json"
    run(
        "localize",
        str(SAMPLE_LOGS / "one-finger-ellipse-clean.mcap"),
        "--shape",
        str(SHAPES / "ellipse.yaml"),
        "-o",
        str(loc),
    )
    r = run("plot", str(SHAPES / "kidney.yaml"), str(loc), "-o", str(tmp_path / "x.png"))
    assert r.returncode == 1
    assert "computed on outline 'ellipse', not on 'kidney'" in r.stderr
    assert not (tmp_path / "x.png").exists()


def test_without_matplotlib_says_which_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    from tactloc import plot

    monkeypatch.setitem(sys.modules, "matplotlib", None)
    with pytest.raises(
        TactlocError,
        match=r"plotting needs matplotlib: install the extra with `pip install 'tactloc\[plot\]'`",
    ):
        plot._pyplot()


def test_from_a_log_to_a_picture_in_one_command(tmp_path: Path) -> None:
    out = tmp_path / "loc.png"
    r = run(
        "plot",
        str(SHAPES / "kidney.yaml"),
        str(SAMPLE_LOGS / "two-finger-kidney-noisy.mcap"),
        "-o",
        str(out),
    )
    assert r.returncode == 0, r.stderr
    assert out.read_bytes().startswith(PNG)


def test_a_log_with_a_shape_is_localized_and_drawn_on_it(tmp_path: Path) -> None:
    log = SAMPLE_LOGS / "two-finger-kidney-noisy.mcap"
    shape = SHAPES / "kidney.yaml"
    with_shape = tmp_path / "on-shape.png"
    r = run("plot", str(log), "--shape", str(shape), "-o", str(with_shape))
    assert r.returncode == 0, r.stderr
    recording = tmp_path / "recording.png"
    assert run("plot", str(log), "-o", str(recording)).returncode == 0
    # two different figures: the outline with the candidates, and the recording
    assert with_shape.read_bytes().startswith(PNG)
    assert with_shape.read_bytes() != recording.read_bytes()
    r = run("plot", str(shape), "--shape", str(shape), "-o", str(tmp_path / "x.png"))
    assert r.returncode == 1
    assert r.stderr == (
        f"Error: {shape}: --shape goes with a log; for a shape give it as the first argument\n"
    )
