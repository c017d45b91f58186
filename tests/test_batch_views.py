"""batch.py (expanding folders, one result or error per log) and views.py (drawing arrays)."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from tactloc.api import localize
from tactloc.batch import default_jobs, expand_logs, localize_many
from tactloc.errors import LogError
from tactloc.views import motion_view, outline_points, segment_points
from tests.conftest import SAMPLE_LOGS, SHAPES

KIDNEY = SHAPES / "kidney.yaml"


def test_expand_logs_searches_folders_sorted_and_keeps_bags_whole(tmp_path: Path) -> None:
    (tmp_path / "b").mkdir()
    (tmp_path / "a").mkdir()
    bag = tmp_path / "a" / "bag"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    (bag / "inside.mcap").write_bytes(b"")
    for name in ("b/2.mcap", "b/1.mcap", "a/z.mcap", "notes.txt"):
        (tmp_path / name).write_bytes(b"")
    (tmp_path / ".hidden").mkdir()
    (tmp_path / ".hidden" / "x.mcap").write_bytes(b"")
    got = expand_logs([tmp_path])
    assert got == sorted(
        [
            str(bag),
            str(tmp_path / "a" / "z.mcap"),
            str(tmp_path / "b" / "1.mcap"),
            str(tmp_path / "b" / "2.mcap"),
        ]
    )
    assert expand_logs([bag]) == [str(bag)]


def test_expand_logs_refusals(tmp_path: Path) -> None:
    with pytest.raises(LogError, match=r"nope: no such log file or directory"):
        expand_logs([tmp_path / "nope"])
    with pytest.raises(LogError, match=r"the directory holds no .mcap log and no ROS 2 bag"):
        expand_logs([tmp_path])


def test_localize_many_gives_one_item_per_log_in_order(tmp_path: Path) -> None:
    good = tmp_path / "good.mcap"
    shutil.copy(SAMPLE_LOGS / "one-finger-kidney-noisy.mcap", good)
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not an mcap file")
    items = list(localize_many([str(good), str(bad)], KIDNEY, jobs=1))
    assert [i.log for i in items] == [str(good), str(bad)]
    assert items[0].exit_status == 0
    assert items[0].doc["kind"] == "localization"
    assert items[1].exit_status == 1
    assert items[1].doc["kind"] == "error"
    assert "not an MCAP file" in items[1].doc["error"]
    assert default_jobs() >= 1


def test_views_of_a_localization() -> None:
    rep = localize(SAMPLE_LOGS / "two-finger-kidney-noisy.mcap", KIDNEY)
    assert rep.profile is not None
    assert rep.log_data is not None
    assert rep.readings is not None
    prof = rep.profile
    ring = outline_points(prof)
    assert ring.shape[1] == 2
    assert np.allclose(ring[0], prof.point(np.array([0.0]))[0])
    seg = segment_points(prof, 0.29, 0.01)  # the short way, across s = 0
    assert np.linalg.norm(seg[0] - seg[-1]) < 0.03
    view = motion_view(prof, rep.log_data, rep.readings, rep.result)
    k = view.t_ns.size
    assert view.contacts.shape == (2, k, 2)
    assert view.centres.shape == (2, k, 2)
    assert np.all(np.diff(view.t_ns) > 0)
    # disk centres are one radius off the contacts
    for f, r in enumerate(view.radii):
        d = np.linalg.norm(view.centres[f] - view.contacts[f], axis=1)
        assert np.allclose(d, r, rtol=1e-9)
    assert view.pose.shape[1] == 3
    assert view.pose.shape[0] == view.pose_t_ns.size > 0
