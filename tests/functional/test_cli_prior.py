"""``tactloc localize LOG --prior LOC.json``: a continuation log, from the command line."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tactloc.io.log_file import read_log, write_log
from tests.cli import run
from tests.conftest import SAMPLE_LOGS, SHAPES
from tests.localize.test_continuation import cut

KIDNEY = SHAPES / "kidney.yaml"


def _parts(tmp_path: Path, du: float = 0.0) -> tuple[Path, Path]:
    log = read_log(SAMPLE_LOGS / "two-finger-kidney-noisy.mcap")
    split = int(log.t_ref_ns + 0.6 * (log.t_end_ns - log.t_ref_ns))
    a, b = tmp_path / "a.mcap", tmp_path / "b.mcap"
    write_log(cut(log, log.t_ref_ns, split), a)
    write_log(cut(log, split + 20_000_000, log.t_end_ns + 1, du), b)
    r = run("localize", a, "--shape", KIDNEY, "-o", tmp_path / "a.json")
    assert r.returncode == 0, r.stderr
    return tmp_path / "a.json", b


def test_prior_continues_and_is_unique_where_the_rest_alone_is_not(tmp_path: Path) -> None:
    prior, rest = _parts(tmp_path)
    r = run("localize", rest, "--shape", KIDNEY, "--prior", prior)
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert len(doc["candidates"]) == 1
    assert doc["candidates"][0]["parameters"]["names"][:2] == ["s0", "s1"]
    assert "last_reading" in doc
    assert "continued from" in r.stderr
    alone = json.loads(run("localize", rest, "--shape", KIDNEY, "--max-candidates", "0").stdout)
    assert len(alone["candidates"]) > 1
    whole = json.loads(
        run("localize", SAMPLE_LOGS / "two-finger-kidney-noisy.mcap", "--shape", KIDNEY).stdout
    )
    for kc, kw in zip(
        doc["candidates"][0]["contacts"], whole["candidates"][0]["contacts"], strict=True
    ):
        assert abs(kc["s_end"] - kw["s_end"]) < 0.5 * kw["sigma_s"]


def test_a_reset_encoder_is_one_line_and_status_1(tmp_path: Path) -> None:
    prior, rest = _parts(tmp_path, du=2.0)
    r = run("localize", rest, "--shape", KIDNEY, "--prior", prior)
    assert r.returncode == 1
    assert "the encoders were reset, or this log does not continue" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_max_gap(tmp_path: Path) -> None:
    prior, rest = _parts(tmp_path)
    r = run("localize", rest, "--shape", KIDNEY, "--prior", prior, "--max-gap", "0.001")
    assert r.returncode == 1
    assert "(at most --max-gap = 0.001 s, and not before it): it does not continue it" in r.stderr


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (("--at", "0.1,0.5"), "--at does not go with --prior"),
        (("--advise",), "--advise does not go with --prior"),
        (("--shape", KIDNEY), "--prior takes one LOG and one --shape"),
    ],
)
def test_usage(tmp_path: Path, extra: tuple[str, ...], message: str) -> None:
    prior, rest = _parts(tmp_path)
    r = run("localize", rest, "--shape", KIDNEY, "--prior", prior, *extra)
    assert r.returncode in (1, 2)
    assert message in r.stderr


def test_prior_with_follow(tmp_path: Path) -> None:
    from tactloc.io.stream import lines_of

    prior, rest = _parts(tmp_path)
    body = "\n".join(lines_of(read_log(rest))) + "\n"
    r = run("localize", "--follow", "-", "--shape", KIDNEY, "--prior", prior, input=body)
    assert r.returncode == 0, r.stderr
    last = [json.loads(x) for x in r.stdout.splitlines()][-1]
    assert last["final"] is True
    assert last["state"] == "unique"
    whole = run("localize", rest, "--shape", KIDNEY, "--prior", prior)
    (a,) = last["candidates"]
    (b,) = json.loads(whole.stdout)["candidates"]
    for ka, kb in zip(a["contacts"], b["contacts"], strict=True):
        assert abs(ka["s_end"] - kb["s_end"]) < 1e-3 * kb["sigma_s"]


def test_prior_writes_mcap_too(tmp_path: Path) -> None:
    prior, rest = _parts(tmp_path)
    out = tmp_path / "cont.mcap"
    r = run("localize", rest, "--shape", KIDNEY, "--prior", prior, "--format", "mcap", "-o", out)
    assert r.returncode == 0, r.stderr
    assert out.stat().st_size > 1000


def test_replan_writes_mcap_too(tmp_path: Path) -> None:
    from tests.grasp.test_replan import _trial
    from tests.replan_trials import execution_files

    plan, exe = execution_files(_trial(0.3), 0.5, tmp_path)
    out = tmp_path / "plan2.mcap"
    r = run(
        "plan-grasp", "--replan", exe, "--plan", plan, "--shape", KIDNEY, "--format", "mcap",
        "-o", out,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert out.stat().st_size > 1000
