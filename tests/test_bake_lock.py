"""Issue 15, item 3: one bake writes a store at a time; the lock dies with its process."""

import signal
import subprocess
import sys
import time

import pytest

from aomitsuba.bake.bake import bake
from aomitsuba.bake.lock import lock_path, store_lock
from aomitsuba.character import load_character
from aomitsuba.errors import AomitsubaError
from aomitsuba.motion.synth import synthesize


def test_a_second_writer_is_refused_and_nothing_is_written(tmp_path):
    out = tmp_path / "ds.zarr"
    with store_lock(out):
        with pytest.raises(AomitsubaError, match="another bake is writing this dataset"):
            with store_lock(out):
                pass
        with pytest.raises(AomitsubaError, match="another bake is writing this dataset"):
            bake(load_character("procedural"), [synthesize(frames=5, seed=0)], out, spp=8)
        assert not out.exists()
    with store_lock(out):   # released: taken again
        pass


def test_the_lock_dies_with_a_killed_process(tmp_path):
    out = tmp_path / "ds.zarr"
    holder = subprocess.Popen([sys.executable, "-c",
                               "import sys, time; from aomitsuba.bake.lock import store_lock\n"
                               f"with store_lock({str(out)!r}):\n"
                               "    print('held', flush=True); time.sleep(60)"],
                              stdout=subprocess.PIPE, text=True)
    assert holder.stdout.readline().strip() == "held"
    with pytest.raises(AomitsubaError, match=f"pid {holder.pid}"):
        with store_lock(out):
            pass
    holder.send_signal(signal.SIGKILL)
    holder.wait(10)
    deadline = time.monotonic() + 5
    while True:   # the kernel drops the lock with the process
        try:
            with store_lock(out):
                break
        except AomitsubaError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.05)
    assert lock_path(out).exists()   # the file stays, unlocked: never stale
