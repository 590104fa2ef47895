"""Atomic file writes: write a temp file beside the target, then rename it onto the target.

A reader never sees half a file, and a failed write leaves the old file (if any) untouched.
"""

from __future__ import annotations

import json
import os
import secrets
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from .errors import file_error


@contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a fresh temp path beside ``path``; rename it onto ``path`` on success, remove it on error.

    The temp name keeps ``path``'s suffix, so writers that pick the format by suffix (numpy's
    savez, OpenImageIO, PIL) still work. It is not created beforehand: the writer creates it,
    with the usual permissions. A missing folder is created; a folder or file that cannot be
    written is an AomitsubaError naming ``path`` (never the temp name).
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise file_error(path, f"cannot create its folder ({e.strerror or e})") from None
    # Same folder, so os.replace is a rename on one file system; random part for concurrent writers.
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp{path.suffix}")
    try:
        yield tmp
        os.replace(tmp, path)
    except OSError as e:
        tmp.unlink(missing_ok=True)
        raise file_error(path, f"cannot write ({e.strerror or e})") from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def write_text(path: str | os.PathLike, text: str, encoding: str = "utf-8") -> None:
    """Write ``text`` to ``path`` atomically."""
    with atomic_path(path) as tmp, open(tmp, "w", encoding=encoding) as f:
        f.write(text)


def write_json(path: str | os.PathLike, obj, **dumps_kwargs) -> None:
    """Write ``json.dumps(obj, **dumps_kwargs)`` (no trailing newline) to ``path`` atomically."""
    text = json.dumps(obj, **dumps_kwargs)
    write_text(path, text)


def refuse_overwrite(outputs, inputs) -> None:
    """Raise AomitsubaError naming the output when an output path is one of the inputs (the
    same file, or a path inside an input folder such as a zarr dataset)."""
    ins = [Path(p).resolve() for p in inputs if p is not None]
    for out in outputs:
        o = Path(out).resolve()
        for i in ins:
            if o == i or i in o.parents:
                raise file_error(out, f"would overwrite the input {i}; choose another output path")
