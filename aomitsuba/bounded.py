"""Bounded reading of untrusted files: declared sizes are checked against the real file before
anything is allocated.

- :func:`regular_file`: the path is a regular file (not a FIFO, device or folder, which would
  hang a reader or stream forever).
- :func:`open_regular` / :func:`read_text`: the one way text inputs (joint maps, thresholds,
  scene and character TOML, rig, weight and pose JSON, OBJ, BVH, DeepMimic clips) are opened:
  without blocking on a FIFO, refused unless the open file is a regular file (checked on the
  file itself, so a path swapped after a check cannot slip through) of at most
  ``MAX_TEXT_BYTES`` (and :func:`max_bytes`).
- :func:`check_zip`: every zip member's declared (uncompressed) size is at most
  :func:`max_bytes` (``$AOMITSUBA_MAX_BYTES``, default 4 GiB) in all, and a compressed member
  holds no more than ``MAX_RATIO`` times its compressed size once it is large (a zip bomb).
  zipfile stops decompressing at the declared size, so the declared sizes bound the memory.
- :func:`check_npy_header`: an ``.npy`` header's shape and dtype declare exactly the bytes that
  follow it (a header declaring 1e12 floats over 100 bytes is refused before numpy allocates),
  never an object dtype (pickle).
- :func:`check_npz`: all of it for an ``.npz`` (each member's ``.npy`` header read from the zip).

Every problem is an :class:`~aomitsuba.errors.AomitsubaError` naming the file (and member).
Used by every reader of ``.npz`` and ``.aoz`` files (models, motions, datasets, the CMU
library) and, for :func:`regular_file` and :func:`max_bytes`, by the glTF reader.
"""

from __future__ import annotations

import os
import stat
import zipfile
import zlib
from pathlib import Path
from typing import BinaryIO

import numpy as np

from .errors import file_error

DEFAULT_MAX_BYTES = 4 << 30   # what one file may expand to in memory
MAX_RATIO = 200               # compressed members larger than RATIO_FROM may expand this much
RATIO_FROM = 64 << 20
MAX_HEADER = 10000           # numpy's own limit (it writes headers of a few hundred bytes)
MAX_TEXT_BYTES = 1 << 30     # a text input is parsed in memory (MakeHuman's largest: ~20 MB)


def max_bytes() -> int:
    """The most bytes one untrusted file may expand to: ``$AOMITSUBA_MAX_BYTES`` or 4 GiB."""
    text = os.environ.get("AOMITSUBA_MAX_BYTES")
    if text:
        try:
            value = int(text)
        except ValueError:
            value = 0
        if value <= 0:
            raise file_error("$AOMITSUBA_MAX_BYTES", f"must be a positive integer, got {text!r}")
        return value
    return DEFAULT_MAX_BYTES


def _require_regular(st: os.stat_result, path, what: str) -> int:
    if not stat.S_ISREG(st.st_mode):
        kind = "a folder" if stat.S_ISDIR(st.st_mode) else "not a regular file (a device, FIFO or socket)"
        raise file_error(path, f"is {kind}; expected a {what}")
    return st.st_size


def regular_file(path, what: str = "file") -> int:
    """The size of ``path`` in bytes; AomitsubaError unless it is a regular file (symlinks to
    one are fine)."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise file_error(path, f"no such {what}") from None
    except OSError as e:
        raise file_error(path, f"cannot read ({e.strerror or e})") from None
    return _require_regular(st, path, what)


def open_regular(path, what: str = "file", limit: int | None = MAX_TEXT_BYTES) -> BinaryIO:
    """``path`` opened for reading (binary), or AomitsubaError naming it: missing, not a
    regular file (a FIFO is opened without blocking and refused; so are devices, sockets and
    folders) or over ``limit`` bytes (None: any size; else at most :func:`max_bytes` too)."""
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except FileNotFoundError:
        raise file_error(path, f"no such {what}") from None
    except OSError as e:
        raise file_error(path, f"cannot read ({e.strerror or e})") from None
    try:
        size = _require_regular(os.fstat(fd), path, what)
        if limit is not None and size > min(limit, max_bytes()):
            raise file_error(path, f"holds {size:,} bytes, over the {min(limit, max_bytes()):,} a {what} "
                                   "may have; refused")
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def read_text(path, what: str = "file", encoding: str = "utf-8", limit: int = MAX_TEXT_BYTES) -> str:
    """The text of ``path`` (:func:`open_regular`; newlines translated as ``Path.read_text``
    does), or AomitsubaError naming it, also for text that is not ``encoding``."""
    with open_regular(path, what, limit) as f:
        data = f.read(min(limit, max_bytes()) + 1)   # a file growing meanwhile stays bounded
    if len(data) > min(limit, max_bytes()):
        raise file_error(path, f"grew past {min(limit, max_bytes()):,} bytes while read; refused")
    try:
        text = data.decode(encoding)
    except UnicodeDecodeError as e:
        raise file_error(path, f"not UTF-8 text (byte {e.start})") from None
    return text.replace("\r\n", "\n").replace("\r", "\n")


def check_zip(z: zipfile.ZipFile, path) -> int:
    """Raise AomitsubaError naming ``path`` when the zip's declared sizes are not bounded (see
    the module docstring); returns the total declared size."""
    total, limit = 0, max_bytes()
    for info in z.infolist():
        size = info.file_size
        if size < 0 or info.compress_size < 0:
            raise file_error(path, f"member {info.filename!r} declares a negative size")
        if info.compress_type != zipfile.ZIP_STORED and size > RATIO_FROM \
                and size > MAX_RATIO * max(info.compress_size, 1):
            raise file_error(path, f"member {info.filename!r} expands {info.compress_size:,} bytes to "
                                   f"{size:,} (a zip bomb?); refused")
        total += size
        if total > limit:
            raise file_error(path, f"declares {total:,}+ bytes of content, over the limit of {limit:,} "
                                   "($AOMITSUBA_MAX_BYTES)")
    return total


def check_npy_header(fh, size: int, where) -> tuple[tuple, np.dtype]:
    """Read an ``.npy`` header from the open binary ``fh`` (positioned at its start) holding
    ``size`` bytes in all; (shape, dtype) when they declare exactly the bytes that follow it,
    AomitsubaError naming ``where`` otherwise. ``fh`` is left after the header."""
    fmt = np.lib.format
    try:
        version = fmt.read_magic(fh)
        if version == (1, 0):
            shape, fortran, dtype = fmt.read_array_header_1_0(fh, max_header_size=MAX_HEADER)
        elif version in ((2, 0), (3, 0)):
            shape, fortran, dtype = fmt.read_array_header_2_0(fh, max_header_size=MAX_HEADER)
        else:
            raise ValueError(f"unknown .npy version {version}")
    except (ValueError, EOFError, OSError, SyntaxError, TypeError, RecursionError, MemoryError) as e:
        raise file_error(where, f"not a plain .npy array ({type(e).__name__}: {e})") from None
    if dtype.hasobject:
        raise file_error(where, "is not a plain .npy array: it holds Python objects (pickle); refused")
    count = 1
    for n in shape:
        if n < 0:
            raise file_error(where, f"declares a negative shape {list(shape)}")
        count *= n
    want, have = count * dtype.itemsize, size - fh.tell()
    if want != have:
        raise file_error(where, f"declares shape {list(shape)} of {dtype} ({want:,} bytes) but holds "
                                f"{max(have, 0):,} bytes (truncated or tampered)")
    return shape, dtype


def check_npz(path, what: str = "file", unreadable: str | None = None) -> None:
    """Check an ``.npz`` before ``np.load`` reads it: a regular file, a zip whose declared sizes
    are bounded (:func:`check_zip`) and whose ``.npy`` members each declare exactly their bytes
    (:func:`check_npy_header`). AomitsubaError naming ``path`` (and the member) otherwise;
    ``unreadable`` words a broken zip (default "not a readable WHAT")."""
    path = Path(path)
    regular_file(path, what)
    try:
        with zipfile.ZipFile(path) as z:
            check_zip(z, path)
            for info in z.infolist():
                if not info.filename.endswith(".npy"):
                    continue
                with z.open(info) as fh:
                    check_npy_header(fh, info.file_size, f"{path}: {info.filename}")
    except (zipfile.BadZipFile, EOFError, OSError, RuntimeError, NotImplementedError, zlib.error) as e:
        raise file_error(path, f"{unreadable or f'not a readable {what}'} (truncated or corrupt: "
                               f"{type(e).__name__}: {e})") from None
