"""Opening input files with errors that name the file and say what is wrong."""

from __future__ import annotations

from pathlib import Path
from typing import IO

from tactloc.errors import TactlocError

__all__ = ["open_input", "read_text"]


def open_input(path: str | Path, kind: str, error: type[TactlocError]) -> IO[bytes]:
    """Open ``path`` for binary reading; ``kind`` names it in messages ("log", "shape")."""
    try:
        return open(path, "rb")
    except FileNotFoundError:
        raise error(f"{path}: no such {kind} file") from None
    except IsADirectoryError:
        raise error(f"{path}: is a directory, not a {kind} file") from None
    except OSError as exc:
        raise error(f"{path}: cannot read: {exc.strerror}") from None


def read_text(
    path: str | Path, kind: str, error: type[TactlocError], max_bytes: int | None = None
) -> str:
    """Read a UTF-8 text file of at most ``max_bytes`` bytes."""
    with open_input(path, kind, error) as fh:
        data = fh.read(max_bytes + 1) if max_bytes is not None else fh.read()
    if max_bytes is not None and len(data) > max_bytes:
        raise error(
            f"{path}: the file is larger than {max_bytes} bytes, the most a {kind} file may be"
        )
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        raise error(f"{path}: not a text (UTF-8) file") from None
