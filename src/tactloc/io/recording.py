"""The one entry for reading any log: format 1, or any MCAP file or ROS 2 bag by a topic map."""

from __future__ import annotations

from pathlib import Path

from tactloc._types import Progress
from tactloc.io.bags import bag_without_map, is_bag
from tactloc.io.topic_map import TopicMap, load_topic_map
from tactloc.series import TactileLog

__all__ = ["read_recording"]


def read_recording(
    path: str | Path,
    topics: str | Path | TopicMap | None = None,
    progress: Progress | None = None,
) -> TactileLog:
    """Read a log: format 1 without a topic map, else any MCAP file or ROS 2 bag through it.

    Parameters
    ----------
    path : path
        A format-1 log, any MCAP file, or a ROS 2 bag directory (with ``topics``).
    topics : path or TopicMap, optional
        The topic map (``docs/ros2.md``).
    progress : callable, optional

    Raises
    ------
    LogError, TopicMapError
    """
    from tactloc.io.log_file import read_log
    from tactloc.io.ros2 import read_mapped_log

    if topics is None:
        if is_bag(path):
            raise bag_without_map(path)
        return read_log(path, progress=progress)
    topic_map = topics if isinstance(topics, TopicMap) else load_topic_map(topics)
    return read_mapped_log(path, topic_map, progress)
