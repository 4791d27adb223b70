"""Arrays kept on disk between runs, by name (:class:`ArrayStore`): the speed families' members
(``speed_family``), which cost milliseconds each to build and are the same in every run of one
configuration and one version of this package.

Where: ``$GEARDYN_CACHE_DIR`` if set (``off`` or an empty value: no cache), else
``$XDG_CACHE_HOME/geardyn_ros``, else ``~/.cache/geardyn_ros`` (:func:`cache_dir`). Each store has
a folder there, and in it one folder per *fingerprint*: the bytes of this package's physics
sources (``core/*.py``) and the numpy and numba versions. A change of any of them starts an empty
folder, and the first store a process writes to removes the others. A store keeps at most
``max_bytes`` (``$GEARDYN_CACHE_BYTES``, default 2 GiB); the least recently used entries go first.

An entry is written to a temporary file and renamed into place, so processes that share the
folder (a sweep's workers) never read half an entry. An entry that cannot be read is removed and
reported as missing; a folder that cannot be written is reported once and the store works
without it.
"""

from __future__ import annotations

import contextlib
import hashlib
import math
import mmap
import os
import tempfile
import threading
import time
import warnings
from collections.abc import Sequence
from functools import cache
from pathlib import Path

import numpy as np

__all__ = ["ArrayStore", "cache_dir"]

ENV_DIR = "GEARDYN_CACHE_DIR"
ENV_BYTES = "GEARDYN_CACHE_BYTES"
DEFAULT_BYTES = 2 << 30
_OFF = ("", "off", "none", "0", "false", "no")
_MAGIC = int.from_bytes(b"geardyn1", "little")  # an entry's first 8 bytes
_MAX_NDIM = 8  # an entry's arrays have at most this many dimensions
# an entry up to this size is read, a larger one mapped (a 32-byte spectral radius: 14 us read, 40
# mapped); its pages are not populated at once: the build thread that forms a point's products from
# its members' transitions takes their page faults, off the stepping thread (MAP_POPULATE: 230 us a
# 1 MB member, there)
_READ_BYTES = 1 << 16
# an entry read is marked as used (its time set: the least recently used go first) if it was last
# marked this long ago [s]: not at every read, a system call a member of every run-up
_TOUCH_SECONDS = 600.0


def cache_dir() -> Path | None:
    """The folder of geardyn's caches on this machine, or None when caching is off (see the module
    docstring)."""
    value = os.environ.get(ENV_DIR)
    if value is not None:
        return None if value.strip().lower() in _OFF else Path(value).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "geardyn_ros"


def _max_bytes() -> int:
    value = os.environ.get(ENV_BYTES)
    if value is None:
        return DEFAULT_BYTES
    try:
        out = int(float(value))
    except ValueError:
        out = -1
    if out < 0:
        raise ValueError(f"{ENV_BYTES} = {value!r} is not allowed; allowed: a number of bytes >= 0")
    return out


def _read(buffer, count: int) -> list[np.ndarray]:
    """The ``count`` arrays of an entry: int64 magic, count, then each array's ndim and shape, then
    their float64 data in turn (ValueError if it is not that)."""
    words = len(buffer) // 8
    head = np.frombuffer(buffer, np.int64, min(words, 2 + count * (1 + _MAX_NDIM))).tolist()
    if len(head) < 2 or head[0] != _MAGIC or head[1] != count:
        raise ValueError("not an entry of this many arrays")
    at, shapes = 2, []
    for _ in range(count):
        ndim = head[at] if at < len(head) else -1
        if not 0 <= ndim <= _MAX_NDIM or at + 1 + ndim > len(head):
            raise ValueError("not an entry's header")
        shapes.append(tuple(head[at + 1 : at + 1 + ndim]))
        at += 1 + ndim
    sizes = [math.prod(shape) for shape in shapes]
    pos = 8 * at
    if pos + 8 * sum(sizes) != len(buffer):
        raise ValueError("truncated")
    out = []
    for shape, n in zip(shapes, sizes, strict=True):
        out.append(np.frombuffer(buffer, np.float64, n, pos).reshape(shape))
        pos += 8 * n
    return out


@cache
def fingerprint() -> str:
    """What the stored arrays depend on besides their names: the physics sources and the numeric
    libraries' versions."""
    import numba

    h = hashlib.sha256(f"numpy {np.__version__} numba {numba.__version__}".encode())
    for path in sorted(Path(__file__).parent.glob("*.py")):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:20]


class ArrayStore:
    """Named tuples of arrays in ``root/namespace/<fingerprint>/`` (see the module docstring); any
    thread may use it. A name is any tuple whose ``repr`` is exact (floats, strings, dataclasses of
    them), hashed."""

    def __init__(self, root: Path, namespace: str, *, max_bytes: int | None = None) -> None:
        self.top = Path(root) / namespace
        self.dir = self.top / fingerprint()
        self.max_bytes = _max_bytes() if max_bytes is None else max_bytes
        self._lock = threading.Lock()
        self._total: int | None = None  # the entries' bytes as this process knows them (None: not scanned)
        self._broken = False  # the folder could not be written: reported once, then no writes

    @classmethod
    def default(cls, namespace: str) -> ArrayStore | None:
        """The store ``namespace`` in :func:`cache_dir`, or None when caching is off."""
        root = cache_dir()
        return None if root is None else cls(root, namespace)

    def _path(self, name: tuple) -> Path:
        return self.dir / (hashlib.sha256(repr(name).encode()).hexdigest()[:32] + ".f64")

    def get(self, name: tuple, count: int) -> list[np.ndarray] | None:
        """The ``count`` arrays stored as ``name`` (read-only: a small entry read, a larger one's
        views of the file, mapped, its pages read as they are used), or None."""
        path = self._path(name)
        try:
            with open(path, "rb") as f:
                st = os.fstat(f.fileno())
                small = st.st_size <= _READ_BYTES
                arrays = _read(f.read() if small else mmap.mmap(f.fileno(), 0, prot=mmap.PROT_READ), count)
        except (FileNotFoundError, NotADirectoryError):
            return None
        except (OSError, ValueError):  # a damaged entry: gone, and built again
            with contextlib.suppress(OSError):
                path.unlink(missing_ok=True)
            return None
        if time.time() - st.st_mtime > _TOUCH_SECONDS:  # (least recently used go first)
            with contextlib.suppress(OSError):
                os.utime(path)
        return arrays

    def put(self, name: tuple, arrays: Sequence[np.ndarray]) -> None:
        """Store ``arrays`` (float64) as ``name`` (then keep the store within its bytes)."""
        arrays = [np.ascontiguousarray(a).reshape(np.shape(a)) for a in arrays]
        if any(a.dtype != np.float64 for a in arrays):
            raise TypeError(f"an ArrayStore keeps float64 arrays, not {[str(a.dtype) for a in arrays]}")
        if any(a.ndim > _MAX_NDIM for a in arrays):
            raise ValueError(f"an ArrayStore keeps arrays of at most {_MAX_NDIM} dimensions, not "
                             f"{[a.ndim for a in arrays]}")
        if self._broken or self.max_bytes == 0:
            return
        head = [_MAGIC, len(arrays)] + [x for a in arrays for x in (a.ndim, *a.shape)]
        try:
            self.dir.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=self.dir, suffix=".tmp")
            try:
                with os.fdopen(fd, "wb") as f:
                    f.write(np.array(head, dtype=np.int64).tobytes())
                    for a in arrays:
                        f.write(memoryview(a.reshape(-1)))
                    size = f.tell()
                os.replace(tmp, self._path(name))
            except BaseException:
                Path(tmp).unlink(missing_ok=True)
                raise
        except OSError as exc:
            self._broken = True
            warnings.warn(f"the cache folder {self.dir} cannot be written ({exc}); going on without it "
                          f"(set {ENV_DIR}=off to not try)", RuntimeWarning, stacklevel=2)  # fmt: skip
            return
        with self._lock:
            first = self._total is None
            self._total = (self._total or 0) + size
            full = self._total > self.max_bytes
        if first or full:  # (a scan of the folder: at the first write, then only when over the bound)
            self.prune(others=first)

    def prune(self, *, others: bool = False) -> None:
        """Remove the least recently used entries until they fill 90 % of ``max_bytes`` at most, if
        they fill more (and, with ``others``, the folders of other fingerprints)."""
        try:
            if others:
                for old in self.top.iterdir():
                    if old != self.dir and old.is_dir():
                        for f in old.iterdir():
                            f.unlink(missing_ok=True)
                        old.rmdir()
            entries = []
            for e in os.scandir(self.dir):
                st = e.stat()
                entries.append((st.st_mtime, st.st_size, e.path))
        except OSError:  # another process pruned meanwhile
            return
        total = sum(size for _, size, _ in entries)
        if total <= self.max_bytes:
            entries = []
        for _, size, path in sorted(entries):
            if total <= 0.9 * self.max_bytes:  # (below the bound: not a scan at every write after)
                break
            Path(path).unlink(missing_ok=True)
            total -= size
        with self._lock:
            self._total = total
