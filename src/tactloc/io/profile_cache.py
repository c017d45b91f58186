"""Profiles kept on disk between processes (a shape's profile is built once, not per command).

Building a :class:`~tactloc.geometry.profile.Profile` evaluates the curve at
every node of its parameter grid: 50 ms for the kidney at the default
resolution, 0.7 s for the c-clip, every time a command starts. So
:func:`cached_profile` keeps each profile it builds as a ``.prof`` file (plain
arrays, no pickles: a JSON header naming each array's dtype, shape and place,
then the arrays' bytes, CRC-32 checked) in the cache directory and reads it
back (one read, a few milliseconds; an ``.npz`` of the same arrays took 15-20 ms
to open) the next time the same curve is asked for at the same resolution.

* **Where**: ``$TACTLOC_CACHE_DIR``, else ``$XDG_CACHE_HOME/tactloc``, else
  ``~/.cache/tactloc``. ``TACTLOC_CACHE_DIR`` set to ``off`` (or ``0``,
  ``none``, or empty) turns the cache off.
* **Key**: the curve's ``sha256`` (its canonical definition), the resolution,
  and a fingerprint of the code that builds profiles (the sources of
  :mod:`tactloc.geometry`, and :data:`STATE_FORMAT`): a profile built by other
  code is never read.
* **Safety**: files are written to a temporary name and renamed (concurrent
  workers of a batch race harmlessly); a file that cannot be read, or whose
  arrays do not fit together, is rebuilt; a directory that cannot be written
  is not used (the profile is built as without a cache); at most
  :data:`MAX_CACHED_PROFILES` files are kept (the least recently used go).
"""

from __future__ import annotations

import hashlib
import json
import os
import struct
import tempfile
import zlib
from collections import OrderedDict
from pathlib import Path

import numpy as np

from tactloc.geometry.curves import Curve
from tactloc.geometry.profile import DEFAULT_RESOLUTION, Profile

__all__ = [
    "CACHE_ENV",
    "MAX_CACHED_PROFILES",
    "PROFILES_IN_MEMORY",
    "STATE_FORMAT",
    "cache_dir",
    "cached_profile",
    "clear_memory",
]

#: The environment variable naming the cache directory (``off`` turns the cache off).
CACHE_ENV = "TACTLOC_CACHE_DIR"
#: Values of CACHE_ENV that turn the cache off.
_OFF = {"", "0", "off", "none", "false", "no"}
#: Version of the arrays :meth:`Profile.state` writes and of the file holding them;
#: part of every key (2: one flat ``.prof`` file, was an ``.npz``).
STATE_FORMAT = 2
#: A profile file's first bytes.
_MAGIC = b"TACTLOC-PROFILE\n"
#: Each array starts at a multiple of this many bytes (numpy's aligned loads).
_ALIGN = 64
#: Profile files kept (about 7 MB each at the default resolution); the least
#: recently used beyond this are removed when a new one is written.
MAX_CACHED_PROFILES = 64
#: Profiles also kept in memory, most recently used last (a command asks for its
#: shape's profile twice: to validate the outline and to localize; a batch, a
#: recognition or a Localizer many times): about 7 MB each at the default resolution.
PROFILES_IN_MEMORY = 8

_FINGERPRINT: str | None = None
_IN_MEMORY: OrderedDict[str, Profile] = OrderedDict()


def cache_dir() -> Path | None:
    """The cache directory in use, or None when the cache is off (see the module docstring)."""
    value = os.environ.get(CACHE_ENV)
    if value is not None:
        return None if value.strip().lower() in _OFF else Path(value).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "tactloc"


def _fingerprint() -> str:
    """A hash of the code that builds profiles (every module of :mod:`tactloc.geometry`)."""
    global _FINGERPRINT
    if _FINGERPRINT is None:
        import tactloc.geometry as geometry

        h = hashlib.sha256(f"state {STATE_FORMAT}".encode())
        for src in sorted(Path(geometry.__file__).parent.glob("*.py")):
            h.update(src.name.encode())
            h.update(src.read_bytes())
        _FINGERPRINT = h.hexdigest()[:16]
    return _FINGERPRINT


def clear_memory() -> None:
    """Forget the profiles kept in memory (the files stay): the next request reads its file."""
    _IN_MEMORY.clear()


def _path(folder: Path, curve: Curve, resolution: int) -> Path:
    return folder / f"profile-{curve.sha256()[:32]}-{int(resolution)}-{_fingerprint()}.prof"


def cached_profile(
    curve: Curve, resolution: int = DEFAULT_RESOLUTION, folder: Path | bool | None = True
) -> Profile:
    """The profile of ``curve`` at ``resolution``, from the cache when it holds it, else
    built (and kept there).

    Parameters
    ----------
    curve : Curve
    resolution : int
    folder : path, True or False/None
        The cache directory; True: :func:`cache_dir`; False or None: no cache.

    Raises
    ------
    ShapeError, ValueError
        As :class:`~tactloc.geometry.profile.Profile` does for a curve it cannot
        profile (nothing is cached then).
    """
    where = cache_dir() if folder is True else (folder or None)
    if where is None:
        return Profile(curve, resolution)
    path = _path(Path(where), curve, resolution)
    memo = str(path)
    kept = _IN_MEMORY.get(memo)
    if kept is not None:
        _IN_MEMORY.move_to_end(memo)
        return kept
    prof = _read(path, curve, resolution)
    if prof is None:
        prof = Profile(curve, resolution)
        _write(path, prof)
    _IN_MEMORY[memo] = prof
    while len(_IN_MEMORY) > PROFILES_IN_MEMORY:
        _IN_MEMORY.popitem(last=False)
    return prof


def _read(path: Path, curve: Curve, resolution: int) -> Profile | None:
    """The profile kept at ``path``, or None when it is absent, damaged or of another
    resolution."""
    try:
        state = _load_arrays(path.read_bytes())
        prof = Profile.from_state(curve, state)
        if prof.resolution == int(resolution):
            os.utime(path)  # recently used
            return prof
    except (OSError, ValueError, KeyError, TypeError):  # absent or damaged
        pass
    return None


def _dump_arrays(arrays: dict[str, np.ndarray]) -> bytes:
    """``arrays`` as one file's bytes: magic, header length, JSON header, the arrays.

    The header lists, per array, its name, dtype (``dtype.str``), shape and byte
    offset from the start of the data, and the data's length and CRC-32.
    """
    entries, offset, blobs = [], 0, []
    for name, value in arrays.items():
        a = np.ascontiguousarray(value)
        pad = -offset % _ALIGN
        blobs.append(b"\0" * pad)
        offset += pad
        entries.append([name, a.dtype.str, list(a.shape), offset])
        blobs.append(a.tobytes())
        offset += a.nbytes
    data = b"".join(blobs)
    header = json.dumps(
        {"arrays": entries, "length": len(data), "crc32": zlib.crc32(data)}
    ).encode()
    head = _MAGIC + struct.pack("<I", len(header)) + header
    return head + b"\0" * (-len(head) % _ALIGN) + data


def _load_arrays(raw: bytes) -> dict[str, np.ndarray]:
    """The arrays of :func:`_dump_arrays`' bytes (views of ``raw``, read-only).

    Raises
    ------
    ValueError, KeyError, TypeError
        When the bytes are not such a file, are cut short or fail their CRC.
    """
    if not raw.startswith(_MAGIC):
        raise ValueError("not a profile file")
    at = len(_MAGIC)
    (size,) = struct.unpack_from("<I", raw, at)
    at += 4
    header = json.loads(raw[at : at + size])
    at += size
    at += -at % _ALIGN
    data = memoryview(raw)[at:]
    if len(data) != int(header["length"]) or zlib.crc32(data) != int(header["crc32"]):
        raise ValueError("a profile file cut short or damaged")
    out = {}
    for name, dtype, shape, offset in header["arrays"]:
        kind = np.dtype(dtype)
        if kind.hasobject:
            raise ValueError("object arrays are not read")
        count = int(np.prod(shape, dtype=np.int64))
        out[str(name)] = np.frombuffer(data, kind, count, int(offset)).reshape(shape)
    return out


def _write(path: Path, prof: Profile) -> None:
    """Keep ``prof`` at ``path`` (atomically); a directory that cannot be written is skipped."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=".profile-", suffix=".prof", dir=path.parent)
        try:
            with os.fdopen(fd, "wb") as fh:
                fh.write(_dump_arrays(dict(prof.state())))
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        _trim(path.parent)
    except OSError:
        return


def _trim(folder: Path) -> None:
    """Remove the least recently used profiles beyond MAX_CACHED_PROFILES (and the
    ``.npz`` files of format 1, which no key names any more)."""
    for old in folder.glob("profile-*.npz"):
        old.unlink(missing_ok=True)
    files = sorted(folder.glob("profile-*.prof"), key=lambda f: f.stat().st_mtime, reverse=True)
    for old in files[MAX_CACHED_PROFILES:]:
        old.unlink(missing_ok=True)
