"""Readings as JSON Lines: the input of ``tactloc localize --follow -`` (``docs/online.md``).

The first line (unless the setup comes from a file) is the setup, with the keys
and values of format 1's ``tactloc`` metadata record (``docs/log-format.md``),
as strings or numbers::

    {"kind": "setup", "fingers": 2, "finger0_radius": 0.006, "finger1_radius": 0.005,
     "object_free": "true", "noise_u": 0.004}

then one sample a line::

    {"t": {"sec": 12, "nsec": 500000000}, "finger": 0, "u": 0.31}
    {"t": 12.5, "finger": 0, "angle": -1.2}
    {"t": 12.51, "finger": 1, "in_contact": false}

``t`` is a timestamp (``sec``/``nsec``, as in format 1) or a number of
seconds; a line carries ``u`` or ``angle`` (or both); ``in_contact: false``
marks a loss of contact as in format 1. Blank lines are skipped.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

from tactloc.errors import LogError
from tactloc.io.files import read_text
from tactloc.io.log_file import LOG_FORMAT, setup_from_metadata
from tactloc.localize.online import Sample, samples_of
from tactloc.series import LogSetup, TactileLog

__all__ = ["SampleLines", "lines_of", "read_setup_file", "setup_of"]

#: The largest setup file read (a handful of keys).
SETUP_MAX_BYTES = 1 << 20
#: The keys a sample line may have.
SAMPLE_KEYS = frozenset({"t", "finger", "u", "angle", "in_contact"})


def _value(v: object) -> str | None:
    """A setup value as the metadata record holds it (a string), or None when it is not
    a string, a number or a flag."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return str(int(v)) if v.is_integer() and abs(v) < 2**53 else repr(v)
    if isinstance(v, str):
        return v
    return None


def setup_of(doc: dict[str, Any], source: str) -> LogSetup:
    """The setup a mapping states (a setup line without its ``kind``, or a setup file).

    Raises
    ------
    LogError
        A value that is not a string or a number, or what the metadata record's
        own checks refuse (a missing radius, ``fingers`` not 1 or 2, ...).
    """
    meta: dict[str, str] = {}
    for key, v in doc.items():
        if key == "kind":
            continue
        text = _value(v)
        if text is None:
            raise LogError(
                f"{source}: setup `{key}` = {v!r}: must be a string or a number (the values of "
                "format 1's `tactloc` metadata record)"
            )
        meta[str(key)] = text
    meta.setdefault("format", LOG_FORMAT)
    return setup_from_metadata(meta, source)


def read_setup_file(path: str | Path) -> LogSetup:
    """The setup of a YAML (or JSON) file with the metadata record's keys.

    Raises
    ------
    LogError
        The file cannot be read, is not a mapping, or states an invalid setup.
    """
    import yaml

    text = read_text(path, "setup", LogError, max_bytes=SETUP_MAX_BYTES)
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise LogError(f"{path}: not YAML: {exc}") from None
    if not isinstance(doc, dict):
        raise LogError(
            f"{path}: a setup file is a mapping of the `tactloc` metadata record's keys "
            f"(fingers, finger0_radius, object_free, ...), not {type(doc).__name__}"
        )
    return setup_of(doc, str(path))


def _stamp(t: object, where: str) -> int:
    """Nanoseconds of a sample's ``t``."""
    if isinstance(t, dict):
        sec, nsec = t.get("sec"), t.get("nsec", 0)
        if (
            type(sec) is int
            and type(nsec) is int
            and 0 <= nsec < 1_000_000_000
            and set(t) <= {"sec", "nsec"}
        ):
            return sec * 1_000_000_000 + nsec
    elif isinstance(t, int | float) and not isinstance(t, bool) and math.isfinite(t):
        return round(float(t) * 1e9)
    raise LogError(
        f'{where}: `t` = {t!r}: must be {{"sec": int, "nsec": int in [0, 1e9)}} or a '
        "number of seconds"
    )


def _number(doc: dict[str, Any], key: str, where: str) -> float | None:
    v = doc.get(key)
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise LogError(f"{where}: `{key}` = {v!r}: must be a finite number (radians)")
    return float(v)


class SampleLines:
    """The samples of JSON Lines (module docstring), read lazily.

    Parameters
    ----------
    lines : iterable of str
        The input, line by line (a file or ``sys.stdin``).
    source : str
        What to call it in messages (``<stdin>``, a path).
    setup : LogSetup, optional
        The setup when it does not come as the first line (``--setup``); a setup
        line is then refused.

    Attributes
    ----------
    setup : LogSetup
        Known once :meth:`read_setup` has run.
    line : int
        The number of the last line read.
    """

    def __init__(self, lines: Iterable[str], source: str, setup: LogSetup | None = None):
        self._lines = iter(lines)
        self.source = source
        self.setup = setup
        self.line = 0
        self._given = setup is not None

    def _next_doc(self) -> dict[str, Any] | None:
        for text in self._lines:
            self.line += 1
            if not text.strip():
                continue
            try:
                doc = json.loads(text)
            except json.JSONDecodeError as exc:
                raise LogError(
                    f"{self.where}: not JSON ({exc.msg}): {text.strip()[:80]!r}"
                ) from None
            if not isinstance(doc, dict):
                raise LogError(f"{self.where}: a line is a JSON object, not {text.strip()[:80]!r}")
            return doc
        return None

    @property
    def where(self) -> str:
        return f"{self.source}:{self.line}"

    def read_setup(self) -> LogSetup:
        """The setup: given, or the first line's.

        Raises
        ------
        LogError
            The input is empty, or its first line is not a setup.
        """
        if self.setup is not None:
            return self.setup
        doc = self._next_doc()
        if doc is None:
            raise LogError(f"{self.source}: no input: the first line must be the setup")
        if doc.get("kind") != "setup":
            raise LogError(
                f'{self.where}: the first line must be the setup ({{"kind": "setup", '
                '"fingers": ..., "finger0_radius": ..., "object_free": ...}), or pass '
                "`setup`",
                parameters=("setup",),
            )
        self.setup = setup_of(doc, self.where)
        return self.setup

    def __iter__(self) -> Iterator[Sample]:
        setup = self.read_setup()
        while (doc := self._next_doc()) is not None:
            yield self._sample(doc, setup)

    def _sample(self, doc: dict[str, Any], setup: LogSetup) -> Sample:
        where = self.where
        if doc.get("kind") == "setup":
            raise LogError(
                f"{where}: a second setup line (the setup comes once, first"
                + (", and was given as a file)" if self._given else ")")
            )
        extra = sorted(set(doc) - SAMPLE_KEYS)
        if extra:
            raise LogError(
                f"{where}: unknown keys {extra}: a sample line has `t`, `finger` and `u` or "
                "`angle` (and `in_contact`)"
            )
        if "t" not in doc:
            raise LogError(f"{where}: a sample line lacks `t`")
        t = _stamp(doc["t"], where)
        finger = doc.get("finger")
        if type(finger) is not int or not 0 <= finger < setup.fingers:
            raise LogError(
                f"{where}: `finger` = {finger!r}: must be an integer in [0, {setup.fingers - 1}] "
                f"(the setup has {setup.fingers})"
            )
        contact = doc.get("in_contact", True)
        if contact is not True and contact is not False:
            raise LogError(f"{where}: `in_contact` = {contact!r}: must be true or false")
        u, angle = _number(doc, "u", where), _number(doc, "angle", where)
        if contact and u is None and angle is None:
            raise LogError(f"{where}: a sample line carries `u` or `angle` (or both)")
        return Sample(t, finger, u=u, angle=angle, in_contact=contact)


def lines_of(log: TactileLog, setup: bool = True) -> Iterator[str]:
    """A recording as the JSON Lines ``--follow -`` reads (a recording replayed as a hand
    would stream it): the setup line (unless ``setup`` is False; the log's metadata
    record) then one sample a line in time order (:func:`~tactloc.localize.online.samples_of`)."""
    if setup:
        yield json.dumps({"kind": "setup", **log.setup.metadata})
    for smp in samples_of(log):
        doc: dict[str, Any] = {
            "t": {"sec": smp.t_ns // 1_000_000_000, "nsec": smp.t_ns % 1_000_000_000},
            "finger": smp.finger,
        }
        if not smp.in_contact:
            doc["in_contact"] = False
        if smp.u is not None:
            doc["u"] = smp.u
        if smp.angle is not None:
            doc["angle"] = smp.angle
        yield json.dumps(doc)
