"""One writer per dataset: an OS file lock held while a bake plans and writes a store.

The lock is ``flock`` on ``.<store name>.lock`` beside the store (so it exists before the store
does): the kernel drops it when the process ends, however it ends (kill -9 included), so it is
never stale. Readers take no lock. A second bake of the same store refuses with one line.

The file is never removed by aomitsuba. If someone removes (or replaces) it while a bake runs,
a second bake could take a lock on the new file: the holder therefore checks, before each
chunk (:meth:`StoreLock.check`), that the path still names the file it locked, and stops with
one line when it does not (its finished chunks stay; a rerun resumes). Taking the lock checks
the same after ``flock``, so a file removed in between is never trusted.
"""

from __future__ import annotations

import fcntl
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from ..errors import AomitsubaError, file_error

ATTEMPTS = 10   # a lock file removed between open and flock is opened again


def lock_path(store) -> Path:
    """The lock file of ``store``: ``.<name>.lock`` in its folder."""
    store = Path(store).resolve()
    return store.with_name(f".{store.name}.lock")


def _same_file(fd: int, path: Path) -> bool:
    try:
        st = os.stat(path)
    except OSError:
        return False
    me = os.fstat(fd)
    return (st.st_dev, st.st_ino) == (me.st_dev, me.st_ino)


class StoreLock:
    """The write lock of a store, held (see :func:`store_lock`)."""

    def __init__(self, store, path: Path, fd: int):
        self.store, self.path, self._fd = store, path, fd

    def check(self) -> None:
        """AomitsubaError naming the lock file unless it is still the file this lock holds
        (someone removed or replaced it, and another bake may have taken the new one)."""
        if not _same_file(self._fd, self.path):
            raise file_error(self.path, f"the lock file of {self.store} was removed or replaced while this "
                                        "bake ran; stopped, so that two bakes never write the dataset at "
                                        "once (finished chunks are kept: rerun to resume)")


@contextmanager
def store_lock(store) -> Iterator[StoreLock]:
    """Hold the write lock of ``store`` for the block, or raise AomitsubaError at once when
    another process (or another open in this one) holds it."""
    path = lock_path(store)
    path.parent.mkdir(parents=True, exist_ok=True)
    for _ in range(ATTEMPTS):
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
            os.close(fd)
            raise AomitsubaError(f"{store}: another bake is writing this dataset (pid {holder}); "
                                 "wait for it to finish, then rerun to resume") from None
        except BaseException:
            os.close(fd)
            raise
        if _same_file(fd, path):
            break
        os.close(fd)   # removed between open and flock: that lock guards nothing
    else:
        raise file_error(path, f"the lock file keeps disappearing ({ATTEMPTS} tries); cannot lock {store}")
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, str(os.getpid()).encode(), 0)
        yield StoreLock(store, path, fd)
    finally:
        os.close(fd)   # releases the lock
