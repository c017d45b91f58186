"""Which part is this (issue 17, part 2): one log against several shapes."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from tactloc.geometry.curves import MirroredCurve, ellipse_curve
from tactloc.geometry.profile import Profile
from tactloc.geometry.similarity import similarity
from tactloc.io.log_file import write_log
from tactloc.io.shape_file import load_shape
from tactloc.kinematics.rolling import PiecewiseLinear
from tactloc.recognition import recognize
from tactloc.simulate import FingerMotion, Scenario, simulate
from tests.cli import run
from tests.conftest import SAMPLE_LOGS, SHAPES

KIDNEY = SHAPES / "kidney.yaml"
ONE = SAMPLE_LOGS / "one-finger-kidney-noisy.mcap"
LIBRARY = [SHAPES / f"{n}.yaml" for n in ("kidney", "cam", "ellipse", "limacon", "nurbs-lobe")]


def _rolled_log(prof: Profile, seed: int, path: Path) -> Path:
    """A 3 s one-finger log on ``prof`` from 30 % of its perimeter, written to ``path``."""
    sc = Scenario(
        fingers=(FingerMotion(0.006, 0.3 * prof.perimeter, PiecewiseLinear.constant(2.0)),),
        duration=3.0,
        noise_u=0.004,
        noise_angle=0.0005,
        seed=seed,
    )
    with path.open("wb") as fh:
        write_log(simulate(sc, prof).log, fh)
    return path


def test_a_mirrored_curve_is_the_mirror_image_counterclockwise() -> None:
    base = load_shape(KIDNEY).curve
    mirror = MirroredCurve(base)
    t = np.linspace(0, base.period, 50, endpoint=False)
    d = mirror.derivatives(t, 3)
    ref = base.derivatives(base.period - t, 3)
    assert np.allclose(d[0], ref[0] * [-1, 1])
    assert np.allclose(d[1], -ref[1] * [-1, 1])  # reversed, mirrored
    prof = Profile(mirror, 4096)
    orig = Profile(base, 4096)
    assert prof.perimeter == pytest.approx(orig.perimeter, rel=1e-12)
    assert prof.total_turning == pytest.approx(2 * np.pi)  # still counterclockwise
    # the curvature read backwards
    s = np.linspace(0, orig.perimeter, 101)[1:-1]
    assert np.allclose(prof.curvature(s), orig.curvature(orig.perimeter - s), atol=1e-6)


def test_a_mirrored_line_and_arc_outline_keeps_its_pieces_on_their_sides() -> None:
    """A DXF part (lines and arcs: the speed and curvature jump at every joint): on a
    breakpoint the mirror gives the piece to its right, as every curve does."""
    base = load_shape(SHAPES / "rounded-rectangle.yaml").curve
    mirror = MirroredCurve(base)
    T = base.period
    # 60 x 40 mm with 5 mm corners: the perimeter by hand
    exact = 2 * (0.05 + 0.03) + 2 * np.pi * 0.005
    assert Profile(mirror, 4096).perimeter == pytest.approx(exact, rel=1e-12)
    assert np.array_equal(np.sort(np.mod(T - base.breakpoints, T)), mirror.breakpoints)
    for b in base.breakpoints:
        m = np.mod(T - b, T)  # the mirror's joint there
        right = mirror.derivatives(np.array([m]), 2)[:, 0]
        left = mirror.derivatives(np.array([np.nextafter(m if m > 0 else T, -np.inf)]), 2)[:, 0]
        # right of the mirror's joint: the base's piece left of its joint, and vice versa
        base_left = base.derivatives(np.array([np.nextafter(b if b > 0 else T, -np.inf)]), 2)
        base_right = base.derivatives(np.array([b]), 2)
        assert np.allclose(right[1], -base_left[1, 0] * [-1, 1], atol=1e-9)
        assert np.allclose(right[2], base_left[2, 0] * [-1, 1], atol=1e-6)
        assert np.allclose(left[1], -base_right[1, 0] * [-1, 1], atol=1e-9)
    # the curvature read backwards, away from the joints
    prof, orig = Profile(mirror, 4096), Profile(base, 4096)
    s = (np.arange(400) + 0.5) / 400 * orig.perimeter
    assert np.allclose(prof.curvature(s), orig.curvature(orig.perimeter - s), atol=1e-6)


def test_a_symmetric_cad_part_is_its_own_mirror_image(tmp_path: Path) -> None:
    rect = SHAPES / "rounded-rectangle.yaml"
    log = _rolled_log(Profile(load_shape(rect).curve, 4096), 2, tmp_path / "rect.mcap")
    rec = recognize(log, [rect, KIDNEY], allow_flipped=True)
    assert "rounded-rectangle is its own mirror image: tried once" in rec.notes
    assert [s.name for s in rec.shapes].count("rounded-rectangle (flipped)") == 0
    assert rec.recognized is not None
    assert rec.recognized.name == "rounded-rectangle"


def test_similarity_finds_scaled_and_congruent_copies_only() -> None:
    a = Profile(ellipse_curve(0.05, 0.03), 4096)
    scaled = similarity(a, Profile(ellipse_curve(0.055, 0.033, (0.01, 0.0), 0.7), 4096))
    assert scaled is not None
    assert scaled.scale == pytest.approx(1.1, rel=1e-9)
    assert not scaled.congruent
    assert similarity(a, Profile(ellipse_curve(0.05, 0.031), 4096)) is None
    kid = Profile(load_shape(KIDNEY).curve, 4096)
    assert similarity(kid, kid).congruent  # type: ignore[union-attr]
    assert similarity(kid, Profile(MirroredCurve(load_shape(KIDNEY).curve), 4096)) is None


def test_the_kidney_log_is_recognized_among_five_parts() -> None:
    rec = recognize(ONE, LIBRARY)
    assert rec.recognized is not None
    assert rec.recognized.name == "kidney"
    assert [s.status for s in rec.shapes[1:]] == ["rejected"] * 4


def test_a_flipped_part_is_recognized_as_flipped(tmp_path: Path) -> None:
    prof = Profile(MirroredCurve(load_shape(KIDNEY).curve), 4096)
    log = _rolled_log(prof, 5, tmp_path / "flipped.mcap")
    plain = recognize(log, [KIDNEY, SHAPES / "cam.yaml"])
    assert plain.recognized is None
    assert not plain.fitting
    rec = recognize(log, [KIDNEY, SHAPES / "cam.yaml"], allow_flipped=True)
    assert rec.recognized is not None
    assert rec.recognized.name == "kidney (flipped)"
    assert rec.recognized.flipped


def test_duplicates_count_once_and_scaled_copies_are_named(tmp_path: Path) -> None:
    lib = tmp_path / "lib"
    lib.mkdir()
    shutil.copy(KIDNEY, lib / "a.yaml")
    shutil.copy(KIDNEY, lib / "b.yaml")
    (lib / "egg.yaml").write_text(
        "format: 1\nname: egg\ncurve:\n  type: ellipse\n  a: 0.05\n  b: 0.03\n"
    )
    (lib / "big-egg.yaml").write_text(
        "format: 1\nname: big-egg\ncurve:\n  type: ellipse\n  a: 0.055\n  b: 0.033\n"
    )
    rec = recognize(ONE, [lib])
    assert rec.duplicates == (("kidney", "kidney"),)
    assert [s.name for s in rec.shapes].count("kidney") == 1
    assert any(
        (a == "big-egg" and b == "egg") or (a == "egg" and b == "big-egg")
        for a, b, _ in rec.similar
    )
    assert any("scaled by" in n for n in rec.notes)


def test_the_command_gives_a_recognition_document(tmp_path: Path) -> None:
    args = ["localize", str(ONE)]
    for s in LIBRARY[:3]:
        args += ["--shape", str(s)]
    r = run(*args)
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["kind"] == "recognition"
    assert doc["recognized"] == "kidney"
    assert doc["shapes"][0]["localization"]["kind"] == "localization"
    assert all("_parameters" not in s for s in doc["shapes"])
    # a folder, and a batch of logs: JSON Lines, one recognition per log
    lib = tmp_path / "lib"
    lib.mkdir()
    for s in LIBRARY[:3]:
        shutil.copy(s, lib / s.name)
    r = run("localize", str(ONE), str(SAMPLE_LOGS / "one-finger-ellipse-clean.mcap"),
            "--shapes", str(lib), "--jobs", "1")  # fmt: skip
    assert r.returncode == 0, r.stderr
    docs = [json.loads(x) for x in r.stdout.splitlines()]
    assert [d["kind"] for d in docs] == ["recognition", "recognition"]
    assert [d["recognized"] for d in docs] == ["kidney", "ellipse"]
    # no shape fits: exit 3
    r = run("localize", str(ONE), "--shape", str(SHAPES / "cam.yaml"), "--shape",
            str(SHAPES / "ellipse.yaml"))  # fmt: skip
    assert r.returncode == 3
    assert json.loads(r.stdout)["recognized"] is None


def test_when_several_parts_fit_the_advice_tells_them_apart(tmp_path: Path) -> None:
    from tactloc.api import simulate_log
    from tactloc.io.results import recognition_to_json

    log = tmp_path / "short.mcap"
    simulate_log(
        {
            "shape": str(SHAPES / "cam.yaml"),
            "duration": 1.5,
            "rates": {"contact": 100, "angle": 100},
            "noise": {"u": 0.004, "angle": 0.0005},
            "seed": 2,
            "fingers": [{"radius": 0.005, "start": {"fraction": 0.3}, "omega": 2.0}],
        },
        log,
    )
    lib = [SHAPES / "cam.yaml", KIDNEY, SHAPES / "nurbs-lobe.yaml"]
    rec = recognize(log, lib)
    assert rec.recognized is None
    assert len(rec.fitting) >= 2
    assert rec.advice is not None
    best = rec.advice.best
    assert best is not None
    assert best.separates_all
    # every considered candidate belongs to one of the fitting shapes, as numbered there
    assert set(rec.advice.candidate_shapes) <= set(range(len(rec.fitting)))
    doc = recognition_to_json(rec)
    names = {c["shape"] for c in doc["advice"]["candidates"]}
    assert names == {f.name for f in rec.fitting}
    assert doc["advice"]["summary"].startswith("roll finger 0")


def test_a_part_that_fits_only_before_a_slip_is_rejected_when_another_fits_throughout(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The clean two-finger ellipse log: on the kidney alone its first half fits (a stretch
    of the kidney looks like the ellipse over 14 mm), and, the readings after it left
    unchecked, the localization explains the rest by a slip; against both, the ellipse
    fits every reading, so the kidney is rejected."""
    from tactloc.localize import run

    monkeypatch.setattr(run, "SLIP_AFTER_FRACTION", 2.0)  # never: this guard alone
    log = SAMPLE_LOGS / "two-finger-ellipse-clean.mcap"
    alone = recognize(log, [SHAPES / "kidney.yaml"])
    assert alone.shapes[0].status == "fits"
    assert alone.shapes[0].report is not None
    assert alone.shapes[0].report.result.consistent_until is not None
    rec = recognize(log, [SHAPES / "kidney.yaml", SHAPES / "ellipse.yaml"])
    assert rec.recognized is not None
    assert rec.recognized.name == "ellipse"
    kidney = next(s for s in rec.shapes if s.name == "kidney")
    assert kidney.status == "rejected"
    assert kidney.exit_status == 3
    assert kidney.reason is not None
    assert re.match(
        r"only the readings up to t = [0-9.]+ s fit \(a finger would have slipped after them\), "
        r"while ellipse fits all of them: no slip is needed to explain the log",
        kidney.reason,
    )
