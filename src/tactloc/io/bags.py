"""Recognizing recordings by their path, without reading them (cheap: no heavy imports)."""

from __future__ import annotations

from pathlib import Path

from tactloc.errors import LogError

__all__ = ["bag_without_map", "is_bag", "is_log_path"]


def is_bag(path: str | Path) -> bool:
    """A directory holding ``metadata.yaml`` (a ROS 2 bag)."""
    p = Path(path)
    return p.is_dir() and (p / "metadata.yaml").is_file()


def is_log_path(path: str | Path) -> bool:
    """A recording rather than a result document or a shape: an ``.mcap`` file or a ROS 2 bag."""
    return str(path).endswith(".mcap") or is_bag(path)


def bag_without_map(path: str | Path) -> LogError:
    """The error of a bag directory given without a topic map (its messages say nothing of
    which topic is which finger)."""
    return LogError(
        f"{path}: a ROS 2 bag directory; say where the finger readings are with "
        "a topic map, `topics` (see docs/ros2.md)",
        parameters=("topics",),
    )
