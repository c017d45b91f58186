"""Writing results safely: JSON values, ``kind``/``tactloc_version``, and atomic output files.

An output appears only when its writer succeeds: a temporary file in the target
directory is renamed over the target, so a failure never leaves a half-written
file, and an existing file is left untouched.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

from tactloc import __version__
from tactloc.errors import TactlocError

__all__ = ["atomic_output", "dumps", "jsonable"]


def jsonable(value: Any) -> Any:
    """Convert numpy scalars/arrays, tuples and non-finite floats to plain JSON values.

    Non-finite floats become ``null``.
    """
    try:
        import numpy as np
    except ImportError:  # pragma: no cover - numpy is a hard dependency
        np = None  # type: ignore[assignment]
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if np is not None and isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if np is not None and isinstance(value, np.generic):
        return jsonable(value.item())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def dumps(doc: dict[str, Any], indent: int | None = None) -> str:
    """Serialize a result document (with ``tactloc_version`` filled in when absent)."""
    out = {"kind": doc["kind"], "tactloc_version": __version__}
    out.update(doc)
    return json.dumps(jsonable(out), indent=indent, allow_nan=False)


@contextlib.contextmanager
def atomic_output(path: str | Path | None, binary: bool = False) -> Iterator[IO[Any]]:
    """Open an output that appears only when the block succeeds.

    ``path`` None or ``-`` yields stdout. Otherwise a temporary file is created
    in the target directory and renamed over ``path`` on success; on any error
    it is removed and an existing file at ``path`` is left untouched.
    """
    if path is None or str(path) == "-":
        if not binary:
            yield sys.stdout
            return
        # binary writers (MCAP) need tell(), which a pipe lacks: buffer, then copy
        buf = io.BytesIO()
        yield buf
        sys.stdout.buffer.write(buf.getvalue())
        sys.stdout.buffer.flush()
        return
    target = Path(path)
    parent = target.parent if str(target.parent) else Path(".")
    if not parent.is_dir():
        raise TactlocError(f"{target}: cannot write: directory {parent} does not exist")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=parent)
    except OSError as exc:
        raise TactlocError(f"{target}: cannot write: {exc.strerror}") from None
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the file the usual mode
        with os.fdopen(fd, "wb" if binary else "w", encoding=None if binary else "utf-8") as fh:
            yield fh
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
