"""Atomic file writes: write a temp file beside the target, then rename it onto the target.

A reader never sees half a file, and a failed write leaves the old file (if any) untouched.
Temporary names fit the file system's name limit (255 bytes) and carry the writer's pid, so the
leftovers of a killed writer (``kill -9``) are removed by the next write of the same path.
:func:`refuse_overwrite` keeps outputs off inputs in both directions; :func:`all_or_nothing`
makes a command's several outputs appear together or not at all.
"""

from __future__ import annotations

import json
import os
import secrets
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from .errors import file_error

NAME_MAX = 255   # bytes in one path component (ext4, xfs, btrfs, APFS, NTFS in UTF-16 units)
_TAG = ".aotmp"  # marks our temporary names: ".<head>~<pid>-<random>.aotmp<suffix>"


def _head(name: str, room: int) -> str:
    """The longest prefix of ``name`` whose UTF-8 encoding fits in ``room`` bytes."""
    b = name.encode("utf-8", "surrogateescape")[:max(room, 0)]
    return b.decode("utf-8", "ignore")


def temp_name(path: str | os.PathLike, tag: str = _TAG) -> Path:
    """A fresh temporary path beside ``path`` (not created), keeping its suffix, at most
    ``NAME_MAX`` bytes long however long ``path``'s name is."""
    path = Path(path)
    suffix = path.suffix if len(path.suffix.encode("utf-8", "surrogateescape")) <= 16 else ""
    middle = f"~{os.getpid()}-{secrets.token_hex(4)}{tag}{suffix}"
    room = NAME_MAX - 1 - len(middle.encode())
    return path.with_name("." + _head(path.name, room) + middle)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, ValueError):
        return True   # someone else's process (or a pid we cannot ask about): leave its files
    return True


def clean_leftovers(path: str | os.PathLike, tag: str = _TAG) -> list[Path]:
    """Remove the temporary files of ``path`` that writers killed mid-write left behind (their
    pid no longer runs); returns what was removed. Files of running writers are kept."""
    path = Path(path)
    suffix = path.suffix if len(path.suffix.encode("utf-8", "surrogateescape")) <= 16 else ""
    removed = []
    try:
        entries = list(os.scandir(path.parent))
    except OSError:
        return removed
    for e in entries:
        name = e.name
        cut = name.rfind("~")
        if not (name.startswith(".") and name.endswith(tag + suffix) and cut > 0):
            continue
        head, pid = name[1:cut], name[cut + 1:].split("-", 1)[0]
        truncated = len(name.encode("utf-8", "surrogateescape")) >= NAME_MAX - 4  # a multi-byte character may be cut
        if not (head == path.name or (truncated and head and path.name.startswith(head))):
            continue
        if pid.isdigit() and not _alive(int(pid)) and e.is_file(follow_symlinks=False):
            try:
                os.unlink(e.path)
                removed.append(Path(e.path))
            except OSError:
                pass
    return removed


@contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a fresh temp path beside ``path``; rename it onto ``path`` on success, remove it on error.

    The temp name keeps ``path``'s suffix, so writers that pick the format by suffix (numpy's
    savez, OpenImageIO, PIL) still work, and fits the file system's name limit. It is not
    created beforehand: the writer creates it, with the usual permissions. A missing folder is
    created; a folder or file that cannot be written is an AomitsubaError naming ``path``
    (never the temp name). Leftovers of killed earlier writers of ``path`` are removed first.
    """
    path = Path(path)
    if not path.name or path.name in (".", ".."):
        raise file_error(path, "is not a file name")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise file_error(path, f"cannot create its folder ({e.strerror or e})") from None
    clean_leftovers(path)
    # Same folder, so os.replace is a rename on one file system; random part for concurrent writers.
    tmp = temp_name(path)
    try:
        yield tmp
        os.replace(tmp, path)
    except OSError as e:
        tmp.unlink(missing_ok=True)
        raise file_error(path, f"cannot write ({e.strerror or e})") from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


@contextmanager
def all_or_nothing(outputs) -> Iterator[None]:
    """Run a command's writing block so that a failure inside it leaves ``outputs`` as they were.

    Each output that exists is kept aside first (a hard link, or a copy where links are not
    possible); if the block raises, outputs it created are removed and the old ones put back;
    on success the kept copies are dropped. Use it around a command that writes several files
    (or checks something after writing): a refused run then leaves nothing behind.
    """
    kept: dict[Path, Path | None] = {}
    try:
        for out in outputs:
            out = Path(out)
            if out in kept:
                continue
            kept[out] = None
            if out.is_file():
                backup = temp_name(out, ".aokeep")
                try:
                    os.link(out, backup)
                except OSError:
                    import shutil
                    shutil.copy2(out, backup)
                kept[out] = backup
        yield
    except BaseException:
        for out, backup in kept.items():
            try:
                if backup is not None:
                    os.replace(backup, out)
                elif out.is_file() or out.is_symlink():
                    out.unlink()
            except OSError:
                pass
        raise
    else:
        for backup in kept.values():
            if backup is not None:
                backup.unlink(missing_ok=True)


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


def refuse_overwrite(outputs, inputs, replaces=()) -> None:
    """Raise AomitsubaError naming the output when writing it could change an input.

    ``outputs``: paths a command writes (files, or folders it writes into); an output is refused
    when it is an input or lies inside an input folder (such as a zarr dataset). ``replaces``:
    folders a command deletes and writes anew (a viewer folder, a store): refused also when an
    input lies inside them. An empty path (``--out ''``) is refused. Inputs that are None are
    skipped; paths are compared after resolving symlinks and ``..``.
    """
    ins = [(p, Path(p).resolve()) for p in inputs if p is not None]
    for out in [*outputs, *replaces]:
        if str(out) in ("", "."):
            raise file_error(repr(str(out)), "is not an output path; name a file or folder")
    for out in outputs:
        o = Path(out).resolve()
        for _, i in ins:
            if o == i or i in o.parents:
                raise file_error(out, f"would overwrite the input {i}; choose another output path")
    for out in replaces:
        o = Path(out).resolve()
        for p, i in ins:
            if o == i or o in i.parents or i in o.parents:
                raise file_error(out, f"would delete the input {p} (the command replaces this folder); "
                                      "choose another output path")
