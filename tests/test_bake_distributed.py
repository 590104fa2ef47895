"""Dask-sharded bake: identical to one process, survives a killed worker, resumes, reports failures."""

import os
import signal
import subprocess
import sys

import numpy as np
import pytest

from aomitsuba.bake.bake import bake, bake_settings, plan
from aomitsuba.bake.dataset import Dataset
from aomitsuba.bake.distributed import connect, distributed_bake, identical
from aomitsuba.character import load_character
from aomitsuba.errors import AomitsubaError
from aomitsuba.motion.synth import synthesize

ARRAYS = ("ao", "std_error", "features", "rotations", "root_translation", "labels", "sequence",
          "frame_index", "source")
SPP, FRAMES, CHUNK = 16, "0:14", 4   # two motions of 14 frames: 7 chunks, chunk 3 spans both


@pytest.fixture(scope="module")
def character():
    return load_character("procedural")


@pytest.fixture(scope="module")
def motions():
    return [synthesize(frames=30, seed=0), synthesize(frames=30, seed=1)]


@pytest.fixture(scope="module")
def reference(tmp_path_factory, character, motions):
    """The single-process bake every distributed one must equal."""
    out = tmp_path_factory.mktemp("ref") / "ds"
    bake(character, motions, out, SPP, frames=FRAMES, chunk_frames=CHUNK)
    return out


def same(a, b):
    da, db = Dataset.open(a), Dataset.open(b)
    assert da.n_frames == db.n_frames and da.pending_chunks() == db.pending_chunks() == []
    for k in ARRAYS:
        x, y = getattr(da, k), getattr(db, k)
        assert x.shape == y.shape and np.array_equal(x, y), k
    assert identical(a, b) and da.verify() == []


def test_two_workers_equal_single_process(tmp_path, character, motions, reference):
    seen = []
    with connect(workers=2) as client:
        threads = client.run(lambda: __import__("drjit").thread_count())
        s = distributed_bake(character, motions, tmp_path / "ds", SPP, frames=FRAMES,
                             chunk_frames=CHUNK, client=client, progress=seen.append)
    assert list(threads.values()) == [max(1, os.cpu_count() // 2)] * 2   # no oversubscription
    assert (s.workers, s.frames_baked, s.chunks_baked, s.failed) == (2, 28, 7, {})
    assert s.rays == 28 * character.n_vertices * SPP
    done = [p.frames_done for p in seen]
    assert done[0] == 0 and done[-1] == 28 and done == sorted(done) and len(seen) == 8
    same(tmp_path / "ds", reference)


@pytest.mark.parametrize("n_workers", [2, 1])   # 1: the motions' only copy dies too
def test_killed_worker_still_completes_identically(tmp_path, character, motions, reference,
                                                   n_workers):
    killed = []
    with connect(workers=n_workers) as client:
        pids = client.run(os.getpid)

        def kill_a_busy_worker(p):  # SIGKILL a worker holding a task, once, after the first chunk
            if killed or p.frames_this_run == 0:
                return
            busy = [w for w, keys in client.processing().items() if keys]
            if busy:
                os.kill(pids[busy[0]], signal.SIGKILL)
                killed.append(pids[busy[0]])

        s = distributed_bake(character, motions, tmp_path / "ds", SPP, frames=FRAMES,
                             chunk_frames=CHUNK, client=client, progress=kill_a_busy_worker)
    assert killed, "the kill should land mid-bake"
    assert s.failed == {} and s.chunks_baked == 7
    same(tmp_path / "ds", reference)


class Interrupt(Exception):
    pass


def test_interrupted_bake_resumes_on_a_scheduler(tmp_path, character, motions, reference):
    def stop_after_two(p):
        if p.frames_this_run >= 2 * CHUNK:
            raise Interrupt

    with connect(workers=2) as client:
        with pytest.raises(Interrupt):
            distributed_bake(character, motions, tmp_path / "ds", SPP, frames=FRAMES,
                             chunk_frames=CHUNK, client=client, progress=stop_after_two)
    partial = Dataset.open(tmp_path / "ds")
    pending = partial.pending_chunks()
    assert 0 < len(pending) <= 7 - 2 and partial.verify() == []
    # resume on an existing cluster, through its scheduler address
    from distributed import LocalCluster
    with LocalCluster(n_workers=1, threads_per_worker=1, dashboard_address=None) as cluster, \
            connect(scheduler=cluster.scheduler_address) as client:
        s = distributed_bake(character, motions, tmp_path / "ds", SPP, frames=FRAMES,
                             chunk_frames=CHUNK, client=client)
        again = distributed_bake(character, motions, tmp_path / "ds", SPP, frames=FRAMES,
                                 chunk_frames=CHUNK, client=client)
    assert s.chunks_baked == len(pending) and s.frames_baked == sum(
        b - a for a, b in map(partial.chunk_range, pending))
    assert (again.chunks_baked, again.frames_baked) == (0, 0)   # finished chunks are skipped
    same(tmp_path / "ds", reference)


def _cli(*args):
    return [sys.executable, "-m", "aomitsuba", *map(str, args)]


def test_cli_failed_chunk_is_reported_then_rerun(tmp_path, character, motions):
    """A chunk that cannot be written fails after its retries: exit 1, the chunk named, the
    others kept; once the store is fixed a rerun bakes only that chunk."""
    m = tmp_path / "m.npz"
    motions[0].save(m)
    out = tmp_path / "ds"
    plan(character, [motions[0]], out, bake_settings(character, SPP), "0:12", CHUNK)
    os.makedirs(out / "ao" / "c" / "1" / "0" / "blocker")   # zarr cannot rename chunk 1's file
    args = ("bake", "--character", "procedural", "--motion", m, "--frames", "0:12", "--spp", SPP,
            "--chunk-frames", CHUNK, "--out", out, "--workers", 2, "--retries", 1)
    r = subprocess.run(_cli(*args), capture_output=True, text=True)
    assert r.returncode == 1, r.stderr
    assert "chunk 1 failed" in r.stderr and "IsADirectoryError" in r.stderr, r.stderr
    assert "1 chunks failed" in r.stderr and "Traceback" not in r.stderr
    assert Dataset.open(out).pending_chunks() == [1]
    os.rmdir(out / "ao" / "c" / "1" / "0" / "blocker")
    os.rmdir(out / "ao" / "c" / "1" / "0")
    r = subprocess.run(_cli(*args), capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "baked 4 frames (1 chunks)" in r.stdout and "on 2 Dask workers" in r.stdout
    bake(character, [motions[0]], tmp_path / "one", SPP, frames="0:12", chunk_frames=CHUNK)
    assert identical(out, tmp_path / "one")


def test_connect_needs_exactly_one_target():
    with pytest.raises(AomitsubaError, match="exactly one of --workers"):
        with connect():
            pass
    with pytest.raises(AomitsubaError, match="exactly one of --workers"):
        with connect(workers=2, scheduler="tcp://127.0.0.1:8786"):
            pass
    with pytest.raises(AomitsubaError, match="--workers must be >= 1"):
        with connect(workers=0):
            pass

