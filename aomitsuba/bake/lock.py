"""One writer per dataset: an OS file lock held while a bake plans and writes a store.

The lock is ``flock`` on ``.<store name>.lock`` beside the store (so it exists before the store
does): the kernel drops it when the process ends, however it ends (kill -9 included), so it is
never stale. Readers take no lock. A second bake of the same store refuses with one line.
"""

from __future__ import annotations

import fcntl
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from ..errors import AomitsubaError


def lock_path(store) -> Path:
    """The lock file of ``store``: ``.<name>.lock`` in its folder."""
    store = Path(store).resolve()
    return store.with_name(f".{store.name}.lock")


@contextmanager
def store_lock(store) -> Iterator[None]:
    """Hold the write lock of ``store`` for the block, or raise AomitsubaError at once when
    another process (or another open in this one) holds it."""
    path = lock_path(store)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
            raise AomitsubaError(f"{store}: another bake is writing this dataset (pid {holder}); "
                                 "wait for it to finish, then rerun to resume") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, str(os.getpid()).encode(), 0)
        yield
    finally:
        os.close(fd)   # releases the lock
