"""End to end on the CAD examples (straight edges, fillets, a slot): simulate, localize,
advise and plan through the command line, as a user would."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tactloc.api import simulate_log
from tests.cli import run
from tests.conftest import SAMPLE_LOGS, SHAPES

PLATE = SHAPES / "rounded-rectangle.yaml"


def _truth(sim: object, loc: dict, finger: int) -> float:  # type: ignore[type-arg]
    gt = sim.log.ground_truth  # type: ignore[attr-defined]
    t_ns = loc["t_ref_ns"] + loc["t_end"] * 1e9
    return float(gt.contact_at(finger, t_ns, loc["perimeter"]))


def test_two_fingers_on_the_plate_localize_and_plan_to_the_family_middle(tmp_path: Path) -> None:
    """Two fingers rolling over two fillets of the free plate: the truth among the
    candidates (the plate's symmetry and its four alike fillets leave four), and the plan
    from the best candidate goes to the middle of the parallel edges' family of antipodal
    grasps (the full friction margin, far from the fillets)."""
    doc = {
        "shape": str(PLATE),
        "duration": 3.0,
        "object": {"free": True, "omega": 0.2},
        "fingers": [
            {"radius": 0.006, "start": 0.012, "omega": 2.0},
            {"radius": 0.006, "start": 0.108, "omega": -1.8},
        ],
        "rates": {"contact": 100, "angle": 250},
        "noise": {"u": 0.004, "angle": 0.0005},
        "seed": 8,
    }
    sim = simulate_log(doc, tmp_path / "two.mcap")
    r = run("localize", str(tmp_path / "two.mcap"), "--shape", str(PLATE))
    assert r.returncode == 0, r.stderr
    loc = json.loads(r.stdout)
    p = loc["perimeter"]
    truth = [_truth(sim, loc, i) for i in range(2)]
    z = min(
        max(abs((c["contacts"][i]["s_end"] - truth[i] + p / 2) % p - p / 2)
            / c["contacts"][i]["sigma_s"] for i in range(2))
        for c in loc["candidates"]
    )  # fmt: skip
    assert z <= 3.0
    (tmp_path / "loc.json").write_text(r.stdout)
    r = run("plan-grasp", str(tmp_path / "loc.json"), "--shape", str(PLATE))
    assert r.returncode == 0, r.stderr
    plan = json.loads(r.stdout)
    points = sorted(tuple(round(x, 9) for x in t["point"]) for t in plan["targets"])
    assert points == [(-0.03, 0.0), (0.03, 0.0)]  # the middles of the long edges' family
    assert plan["grasp"]["margin"] == pytest.approx(0.4636476, abs=1e-6)


def test_the_plate_sample_log_is_its_two_symmetric_twins() -> None:
    """The bundled plate log (up the right edge, over a fillet, along the top edge into
    the next fillet): two candidates, related by the plate's half-turn symmetry, which
    next-roll names as such (no roll tells them apart)."""
    log = SAMPLE_LOGS / "one-finger-plate-noisy.mcap"
    r = run("localize", str(log), "--shape", str(PLATE))
    assert r.returncode == 0, r.stderr
    loc = json.loads(r.stdout)
    assert len(loc["candidates"]) == 2
    ends = sorted(c["contacts"][0]["s_end"] for c in loc["candidates"])
    assert ends[1] - ends[0] == pytest.approx(loc["perimeter"] / 2, abs=1e-6)
    r = run("next-roll", "-", "--shape", str(PLATE), input=json.dumps(loc))
    assert r.returncode == 0, r.stderr
    advice = json.loads(r.stdout)
    assert advice["symmetry"]["order"] == 2
    (pair,) = advice["unseparated"]
    assert pair["reason"] == "indistinguishable"
    assert pair["shift_m"] == pytest.approx(loc["perimeter"] / 2)


def test_the_slotted_cam_rim_is_one_family_of_grasps() -> None:
    """The disc's rim gives every diameter as a grasp: one family; the slot's bottom and
    the rim opposite it one isolated pair; the finger limit is the slot's 4 mm."""
    from tactloc.geometry.profile import Profile
    from tactloc.grasp.antipodal import antipodal_pairs
    from tactloc.io.shape_file import load_shape

    pairs = antipodal_pairs(Profile(load_shape(SHAPES / "slotted-cam.yaml").curve))
    assert sorted(pp.s_range is None for pp in pairs) == [False, True]
    r = run("shape", "check", str(SHAPES / "slotted-cam.yaml"), "--json")
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["max_finger_radius"] == pytest.approx(0.004, rel=1e-5)
    assert len(doc["edges"]) == 2
    assert len(doc["arcs"]) == 4


def _edge_log(tmp_path: Path, fingers: list[dict], seed: int) -> tuple[object, dict]:  # type: ignore[type-arg]
    doc = {
        "shape": str(PLATE),
        "duration": 2.0 if fingers[1]["omega"] == -1.2 else 3.0,
        "object": {"free": True, "omega": 0.2},
        "fingers": fingers,
        "rates": {"contact": 100, "angle": 250},
        "noise": {"u": 0.004, "angle": 0.0005},
        "seed": seed,
    }
    sim = simulate_log(doc, tmp_path / "log.mcap")
    r = run("localize", str(tmp_path / "log.mcap"), "--shape", str(PLATE))
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stderr
    assert "RuntimeWarning" not in r.stderr
    return sim, json.loads(r.stdout)


def _within(x: float, r: list[float], p: float, tol: float = 1e-6) -> bool:
    return float((x - r[0]) % p) <= r[1] - r[0] + tol or float((r[0] - x) % p) <= tol


@pytest.mark.parametrize("seed", [1, 2, 9])
def test_two_fingers_on_opposite_edges_are_boxes(tmp_path: Path, seed: int) -> None:
    """Both fingers rolling along opposite straight edges: no refusal; every candidate a
    box (dimension 2) of two edge ranges (the four antiparallel edge pairs, all found:
    seeds 1 and 2 found one pair, or none and blamed the radius, before the search was
    seeded on every pair of pieces); the truth's contacts inside one box's ranges."""
    sim, loc = _edge_log(
        tmp_path,
        [
            {"radius": 0.006, "start": 0.005, "omega": 1.5},
            {"radius": 0.006, "start": 0.121, "omega": -1.2},
        ],
        seed,
    )
    p = loc["perimeter"]
    truth = [_truth(sim, loc, i) for i in range(2)]
    assert len(loc["candidates"]) == 4
    assert all(c["family"] == {"dimension": 2, "ends": None} for c in loc["candidates"])
    assert any(
        all(_within(truth[i], c["contacts"][i]["s_end_range"], p) for i in range(2))
        for c in loc["candidates"]
    )
    from tactloc.io.results import localization_from_json

    back = localization_from_json(loc, "loc.json")  # the family reads back
    assert back.result.candidates[0].family is not None
    assert back.result.candidates[0].family.dimension == 2
    # no grasp is planned from contacts the readings do not place
    r = run("plan-grasp", "-", "--shape", str(PLATE), input=json.dumps(loc))
    assert r.returncode == 1
    assert "does not place finger 0 and finger 1: it rolled only along a straight edge" in r.stderr


@pytest.mark.parametrize("seed", [9, 10])
def test_one_finger_on_an_edge_gives_one_parameter_families(tmp_path: Path, seed: int) -> None:
    """Finger 0 along the right edge while finger 1 rolls over a fillet: families of
    dimension 1 whose end pairs share finger 1's contact; the truth on one of them (seed
    9's fit stopped at the edge's end with a 1.3 mm sigma, 3.2 sigma from the truth,
    until any roll on a straight edge was taken for a continuum)."""
    sim, loc = _edge_log(
        tmp_path,
        [
            {"radius": 0.006, "start": 0.004, "omega": 1.2},
            {"radius": 0.006, "start": 0.108, "omega": -1.8},
        ],
        seed,
    )
    p = loc["perimeter"]
    truth = [_truth(sim, loc, i) for i in range(2)]
    hits = 0
    for c in loc["candidates"]:
        fam = c["family"]
        assert fam["dimension"] == 1
        (a0, a1), (b0, b1) = fam["ends"]
        fixed = 1 if c["contacts"][0].get("s_end_range") is not None else 0
        assert (a0, a1)[fixed] == (b0, b1)[fixed]
        k = c["contacts"]
        free = 1 - fixed
        on = _within(truth[free], k[free]["s_end_range"], p)
        near = (
            abs((truth[fixed] - k[fixed]["s_end"] + p / 2) % p - p / 2) <= 3 * k[fixed]["sigma_s"]
        )
        hits += on and near
    assert hits == 1


def test_a_roll_along_one_edge_is_warned_of_as_continua(tmp_path: Path) -> None:
    """One finger 12 mm up the plate's right edge: every straight stretch long enough
    fits, and the warning says the candidates are continua, not points."""
    log = tmp_path / "edge.mcap"
    r = run("simulate", "--shape", str(PLATE), "--duration", "1", "--radius", "0.006",
            "--start-fraction", "0.02", "--omega", "2.0", "--noise-u", "0.003", "--seed", "1",
            "-o", str(log))  # fmt: skip
    assert r.returncode == 0, r.stderr
    r = run("localize", str(log), "--shape", str(PLATE))
    assert r.returncode == 0, r.stderr
    loc = json.loads(r.stdout)
    n = len(loc["candidates"])
    assert n == 4  # the four edges (the short ones too: 30 mm against 12 rolled)
    assert all("s_end_range" in c["contacts"][0] for c in loc["candidates"])
    assert (
        f"Warning: ambiguous: {n} feasible candidates fit the readings ({n} of them continua: "
        "the contacts rolled only along arcs or straight edges" in r.stderr
    )
