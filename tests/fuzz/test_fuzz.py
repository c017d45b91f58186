"""Property-based fuzzing of the input parsers: every input gives a result or a TactlocError, fast.

Bounded for CI (``FUZZ_EXAMPLES``, default 60 per target); run longer with
``TACTLOC_FUZZ_EXAMPLES=10000 python -m pytest tests/fuzz`` (see docs/errors.md
for the last long run).
"""

from __future__ import annotations

import contextlib
import os
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tactloc.errors import TactlocError
from tactloc.geometry.expr import parse_expression
from tactloc.io.log_file import read_log
from tactloc.io.shape_file import parse_shape
from tests.conftest import SAMPLE_LOGS, SHAPES

FUZZ_EXAMPLES = int(os.environ.get("TACTLOC_FUZZ_EXAMPLES", "60"))
#: Seconds one input may take before the contract counts as broken (no hangs).
TIME_BOUND = 10.0
FUZZ = settings(
    max_examples=FUZZ_EXAMPLES,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)

EXPR_ALPHABET = "phi0123456789.+-*/() sincotaexplgqrb_^e,[]'\"\\:;{}=<>!@#$%&|~` \t\n"
TOKENS = [
    "phi",
    "pi",
    "sin(",
    "cos(",
    "tan(",
    "exp(",
    "log(",
    "sqrt(",
    "abs(",
    "(",
    ")",
    "+",
    "-",
    "*",
    "/",
    "**",
    "2",
    "0.5",
    "1e3",
    "__import__",
    ".",
    "lambda",
    ",",
    "x",
]


def _bounded(func, *args):  # type: ignore[no-untyped-def]
    t0 = time.perf_counter()
    with contextlib.suppress(TactlocError):
        func(*args)
    assert time.perf_counter() - t0 < TIME_BOUND


@FUZZ
@given(st.text(alphabet=EXPR_ALPHABET, max_size=120))
def test_expression_parser_random_text(text: str) -> None:
    _bounded(parse_expression, text)


@FUZZ
@given(st.lists(st.sampled_from(TOKENS), max_size=60).map("".join))
def test_expression_parser_token_soup(text: str) -> None:
    def go(t: str) -> None:
        expr = parse_expression(t)
        expr.jet([0.1, 1.0, 2.0], 3)  # evaluating a parsed expression never raises

    _bounded(go, text)


SHAPE_TEXTS = [p.read_text() for p in sorted(SHAPES.glob("*.yaml"))]


@FUZZ
@given(st.sampled_from(SHAPE_TEXTS), st.integers(0, 4000), st.integers(0, 40), st.text(max_size=12))
def test_shape_loader_mutated_files(text: str, at: int, cut: int, insert: str) -> None:
    at = at % (len(text) + 1)
    mutated = text[:at] + insert + text[at + cut :]
    _bounded(parse_shape, mutated)


def documents(
    keys: list[str] | None = None, words: list[str] | None = None
) -> st.SearchStrategy[object]:
    """Random YAML-like documents; ``keys`` for mapping keys and ``words`` as extra leaves."""
    leaves = st.none() | st.booleans() | st.integers(-10, 10) | st.floats(allow_nan=True)
    leaves |= st.text(max_size=8)
    if words:
        leaves |= st.sampled_from(words)
    key = st.sampled_from(keys) if keys else st.text(max_size=8)
    return st.recursive(
        leaves,
        lambda kids: st.lists(kids, max_size=5) | st.dictionaries(key, kids, max_size=5),
        max_leaves=30,
    )


@FUZZ
@given(documents())
def test_shape_loader_random_documents(doc: object) -> None:
    import yaml

    text = yaml.safe_dump({"curve": doc}) if not isinstance(doc, dict) else yaml.safe_dump(doc)
    _bounded(parse_shape, text)


LOG_BYTES = [
    (SAMPLE_LOGS / n).read_bytes()
    for n in ("one-finger-kidney-noisy.mcap", "two-finger-ellipse-clean.mcap")
]


@FUZZ
@given(
    st.sampled_from([0, 1]),
    st.floats(0.0, 1.0),
    st.lists(st.tuples(st.integers(0, 10**6), st.integers(0, 255)), max_size=8),
)
def test_log_reader_truncated_and_mutated(
    tmp_path_factory: pytest.TempPathFactory, which: int, keep: float, flips: list[tuple[int, int]]
) -> None:
    data = bytearray(LOG_BYTES[which][: int(len(LOG_BYTES[which]) * keep)])
    for pos, val in flips:
        if data:
            data[pos % len(data)] = val
    path = Path(tmp_path_factory.mktemp("fuzz")) / "log.mcap"
    path.write_bytes(bytes(data))
    _bounded(read_log, path)


@FUZZ
@given(
    documents(
        keys=[
            "fingers",
            "radius",
            "angle",
            "contact",
            "topic",
            "field",
            "name",
            "sign",
            "offset",
            "in_contact",
            "object_free",
            "noise",
            "u",
            "format",
        ],
        words=["/joint_states", "position", "data", "point", "finger0_joint"],
    )
)
def test_topic_map_loader_random_documents(doc: object) -> None:
    from tactloc.io.topic_map import parse_topic_map

    _bounded(parse_topic_map, doc, "fuzz.yaml")


@pytest.fixture(scope="module")
def ros2_bytes(tmp_path_factory: pytest.TempPathFactory) -> tuple[bytes, Path]:
    from tests.ros2_helpers import map_text, write_ros2

    log = read_log(SAMPLE_LOGS / "two-finger-kidney-noisy.mcap")
    folder = Path(tmp_path_factory.mktemp("ros2fuzz"))
    write_ros2(log, folder / "r.mcap")
    (folder / "map.yaml").write_text(map_text(log))
    return (folder / "r.mcap").read_bytes(), folder / "map.yaml"


@FUZZ
@given(
    st.floats(0.0, 1.0),
    st.lists(st.tuples(st.integers(0, 10**6), st.integers(0, 255)), max_size=8),
)
def test_ros2_reader_truncated_and_mutated(
    tmp_path_factory: pytest.TempPathFactory,
    ros2_bytes: tuple[bytes, Path],
    keep: float,
    flips: list[tuple[int, int]],
) -> None:
    from tactloc.io.recording import read_recording

    raw, map_path = ros2_bytes
    data = bytearray(raw[: int(len(raw) * keep)])
    for pos, val in flips:
        if data:
            data[pos % len(data)] = val
    path = Path(tmp_path_factory.mktemp("fuzz")) / "r.mcap"
    path.write_bytes(bytes(data))
    _bounded(read_recording, path, map_path)
