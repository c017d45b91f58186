"""A recording still being written, sample batch by sample batch (``localize --follow LOG``).

:func:`follow_recording` waits for the file, reads its records as they appear
(:func:`tactloc.io.mcap_stream.tail_records`: new complete chunks, CRCs
checked), and turns each into samples: format 1 through its ``tactloc``
metadata, any other recording (a ROS 2 bag's MCAP file) through a topic map.

A directory is a ROS 2 bag being recorded (``ros2 bag record -s mcap``): its
MCAP files are followed one after the other as the recorder splits them
(``NAME_0.mcap``, ``NAME_1.mcap``, ...: the next one is waited for when one is
finished), each with its own channels, until ``metadata.yaml`` appears (the
recorder writes it when it stops) and every file it lists has been read, or
nothing new comes for the idle timeout.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Generator, Iterator
from pathlib import Path
from typing import Any

from tactloc.errors import LogError
from tactloc.io.bags import bag_without_map
from tactloc.io.files import open_input
from tactloc.io.log_file import Format1Records
from tactloc.io.mcap_stream import tail_records
from tactloc.io.ros2 import MappedRecords, bag_files, part_order
from tactloc.io.topic_map import TopicMap
from tactloc.localize.online import Sample
from tactloc.series import LogSetup

__all__ = ["FollowedRecording", "follow_recording"]

#: Seconds between looks at a file that has not grown.
POLL = 0.05


class FollowedRecording:
    """A recording being written: :attr:`setup` once its metadata has come, and
    :meth:`batches` of samples as its records do.

    Attributes
    ----------
    source : str
    notes : list of str
        What the user should know (an idle end, skipped chunks).
    """

    def __init__(
        self,
        path: str | Path,
        topics: TopicMap | None,
        idle_timeout: float,
        poll: float = POLL,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        self.source = str(path)
        self.notes: list[str] = []
        self._clock, self._sleep = clock, sleep
        deadline = clock() + idle_timeout
        while not Path(path).exists():
            if clock() > deadline:
                raise LogError(
                    f"{path}: no such file after waiting {idle_timeout:g} s (`idle_timeout`) "
                    "for the logger to create it",
                    parameters=("idle_timeout",),
                )
            sleep(poll)
        self._topics = topics
        self._idle_timeout, self._poll = idle_timeout, poll
        self._fh: Any = None
        self._decoder: Format1Records | MappedRecords
        self._records: Iterator[list[object]]
        if Path(path).is_dir():
            if topics is None:
                raise bag_without_map(path)
            self._decoder = MappedRecords(topics, self.source)
            self._records = self._bag_records(Path(path))
        else:
            self._fh = open_input(path, "log", LogError)
            self._decoder = (
                MappedRecords(topics, self.source)
                if topics is not None
                else Format1Records(self.source)
            )
            self._records = tail_records(
                self._fh, self.source, self.notes, idle_timeout=idle_timeout, poll=poll,
                clock=clock, sleep=sleep,
            )  # fmt: skip
        self._early: list[list[Sample]] = []

    def _bag_records(self, folder: Path) -> Generator[list[object], None, None]:
        """The records of a bag's files in recording order, each file followed as it is
        written, its own decoder (channel ids are per file) set before its first record."""
        assert self._topics is not None
        done: set[str] = set()
        since = self._clock()
        while True:
            part = self._next_part(folder, done)
            if part is None:
                if (folder / "metadata.yaml").is_file():
                    if not done:
                        bag_files(folder)  # says why the finished bag has nothing to read
                    return
                if self._clock() - since > self._idle_timeout:
                    self.notes.append(
                        f"{folder}: no new file came into the bag directory for "
                        f"{self._idle_timeout:g} s (the idle timeout) and it has no "
                        "metadata.yaml yet (the recorder writes it when it stops): followed "
                        "up to there"
                    )
                    return
                self._sleep(self._poll)
                continue
            done.add(part.name)
            self._decoder = MappedRecords(self._topics, str(part))
            self._fh = open_input(part, "log", LogError)
            try:
                finished = yield from tail_records(
                    self._fh, str(part), self.notes, idle_timeout=self._idle_timeout,
                    poll=self._poll, clock=self._clock, sleep=self._sleep,
                )  # fmt: skip
            finally:
                self._fh.close()
            if not finished:
                return
            since = self._clock()

    @staticmethod
    def _next_part(folder: Path, done: set[str]) -> Path | None:
        """The first of the bag's MCAP files not yet read: in the order ``metadata.yaml``
        lists them once it is there, else by the recorder's split index."""
        if (folder / "metadata.yaml").is_file():
            try:
                order = bag_files(folder)
            except LogError:
                order = sorted(folder.glob("*.mcap"), key=part_order)
        else:
            order = sorted(folder.glob("*.mcap"), key=part_order)
        return next((p for p in order if p.name not in done), None)

    @property
    def setup(self) -> LogSetup:
        """The setup, reading records until the ``tactloc`` metadata (format 1) has come.

        Raises
        ------
        LogError
            When the recording ends (or goes idle) before it.
        """
        while self._decoder.setup is None:
            batch = next(self._records, None)
            if batch is None:
                if self._fh is not None:
                    self._fh.close()
                raise LogError(
                    f"{self.source}: no `tactloc` metadata record came before the recording "
                    "ended; format 1 writes it first (give a topic map, `topics`, for other "
                    "recordings)",
                    parameters=("topics",),
                )
            samples = self._samples(batch)
            if samples:
                self._early.append(samples)
        return self._decoder.setup

    def _samples(self, batch: list[object]) -> list[Sample]:
        out = []
        for rec in batch:
            for role, finger, t, value in self._decoder.take(rec):
                if value is None:
                    out.append(Sample(t, finger, in_contact=False))
                elif role == "contact":
                    out.append(Sample(t, finger, u=value))
                else:
                    out.append(Sample(t, finger, angle=value))
        out.sort(key=lambda s: s.t_ns)
        return out

    def batches(self) -> Iterator[list[Sample]]:
        """The samples of each new record (a chunk's together), in file order, until the
        recording ends or goes idle."""
        _ = self.setup
        try:
            yield from self._early
            self._early = []
            for batch in self._records:
                samples = self._samples(batch)
                if samples:
                    yield samples
        finally:
            if self._fh is not None:
                self._fh.close()


def follow_recording(
    path: str | Path, topics: TopicMap | None = None, idle_timeout: float = 10.0
) -> FollowedRecording:
    """Follow ``path`` (an MCAP file, or a ROS 2 bag directory) as it is written (see
    :class:`FollowedRecording`)."""
    return FollowedRecording(path, topics, idle_timeout)
