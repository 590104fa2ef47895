"""Scale-out baking on Dask: one task per pending chunk, written straight into the shared store.

The client plans the dataset (:func:`~aomitsuba.bake.bake.plan`: create, or check and extend),
sends the selected motions to the cluster once, and submits one task per chunk without a
marker. A task opens the dataset by path, loads the character by name (from the worker's asset
cache, checked against the dataset's content hash), sets the dataset's Mitsuba variant in its own
process and calls :func:`~aomitsuba.bake.bake.bake_chunk`, which writes the chunk's arrays and
then its marker. Everything that makes a chunk bit-identical to a single-process bake is already
in ``bake_chunk``: a chunk's noise is a function of (seed, chunk) alone. So:

- finished chunks are skipped on rerun (they are not submitted), exactly as in one process;
- a task is idempotent: a retry that finds its chunk's marker (the first attempt finished but
  its worker died before reporting) returns at once;
- a chunk killed mid-write has no marker and is baked again, by a retry or the next run.

Failed tasks are retried ``retries`` times (Dask re-runs a task whose worker died on its own,
up to ``distributed.scheduler.allowed-failures`` times). Chunks that still fail are listed in
the summary; the finished ones stay in the store.

The store path, the asset cache (``$AOMITSUBA_CACHE``) and this package must be the same on
every worker; motion files need not be shared (the motions travel with the bake). See
docs/distributed.md.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import socket
import tempfile
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterator, Sequence

import numpy as np
from distributed import WorkerPlugin

from ..character import load_character
from ..errors import AomitsubaError
from ..motion.synth import synthesize
from . import ao as ao_mod
from .adaptive import Adaptive
from .bake import Progress, Summary, bake, bake_chunk, bake_settings, make_scene, plan
from .dataset import DEFAULT_CHUNK_FRAMES, Dataset
from .lock import store_lock
from .sampling import DEFAULT_REPLICATES, DEFAULT_SAMPLER

DEFAULT_RETRIES = 2


# -- worker side ---------------------------------------------------------------------------

class DrJitThreads(WorkerPlugin):
    """Dask worker plugin: limit Dr.Jit's thread pool so workers sharing a machine don't
    oversubscribe its cores (Dr.Jit uses every core of the machine by default)."""

    name = "aomitsuba-drjit-threads"

    def __init__(self, threads: int):
        self.threads = int(threads)

    def setup(self, worker=None):
        import drjit as dr
        dr.set_thread_count(self.threads)


_WORKER_STATE: dict[tuple, tuple] = {}  # per process: (name, hash, variant, ground) -> (character, scene)


def _character_and_scene(name: str, attrs: dict):
    """The dataset's character (loaded by name, hash checked) and its reusable Mitsuba scene."""
    key = (name, attrs["character_hash"], attrs["variant"], attrs["ground"])
    if key not in _WORKER_STATE:
        character = load_character(name)
        if character.content_hash != attrs["character_hash"]:
            raise AomitsubaError(
                f"worker {socket.gethostname()}: character {name!r} loads with hash "
                f"{character.content_hash}, the dataset holds {attrs['character_hash']} (share "
                f"$AOMITSUBA_CACHE and install the same aomitsuba on every worker)")
        _WORKER_STATE[key] = (character, make_scene(character, attrs))
    return _WORKER_STATE[key]


def bake_chunk_task(path: str, chunk: int, character: str, motions: dict) -> dict:
    """One Dask task: bake ``chunk`` of the dataset at ``path`` unless it is finished.

    Args:
        path: the dataset directory, as every worker sees it.
        character: the character's name (``load_character``).
        motions: entry index -> selected Motion (``Plan.motions``).
    Returns:
        {"chunk", "frames", "rays", "seconds", "resumed"}; ``resumed`` is True when the chunk
        was already finished (a retry after a lost result), with its frames and rays counted.
    """
    ds = Dataset.open(path, "r+")
    attrs = ds.attrs
    if ds.chunk_done(chunk):
        start, stop = ds.chunk_range(chunk)
        return {"chunk": chunk, "frames": stop - start, "rays": ds.chunk_stats(chunk).get(
                    "rays", (stop - start) * attrs["n_vertices"] * attrs["spp"]), "seconds": 0.0,
                "resumed": True}
    ao_mod.resolve_variant(attrs["variant"])  # this process's own Mitsuba variant
    char, scene = _character_and_scene(character, attrs)
    stats = bake_chunk(ds, chunk, char, motions, scene)
    return {"chunk": chunk, **stats, "resumed": False}


# -- client side ---------------------------------------------------------------------------

@contextlib.contextmanager
def connect(workers: int | None = None, scheduler: str | None = None) -> Iterator:
    """A Dask client: a new ``LocalCluster`` of ``workers`` processes, or the cluster at
    ``scheduler`` ("tcp://HOST:PORT"). Exactly one of the two.

    Local workers run one task at a time each (1 thread) and share the machine's cores
    through Dr.Jit: ``cores // workers`` Dr.Jit threads each. Workers of an existing cluster
    keep their own Dr.Jit default (all cores of their machine; run one worker per machine).
    """
    from distributed import Client, LocalCluster
    if (workers is None) == (scheduler is None):
        raise AomitsubaError("give exactly one of --workers N and --scheduler tcp://HOST:PORT")
    if scheduler is not None:
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError, ValueError) as e:
            raise AomitsubaError(f"cannot reach the Dask scheduler {scheduler}: {e}") from None
        with client:
            yield client
        return
    # Worker-side task errors are logged there with tracebacks; the summary reports them.
    if workers < 1:
        raise AomitsubaError(f"--workers must be >= 1, got {workers}")
    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                      dashboard_address=None, silence_logs=logging.CRITICAL) as cluster, \
            Client(cluster) as client:
        client.register_plugin(DrJitThreads(max(1, (os.cpu_count() or 1) // workers)))
        yield client


@dataclass
class DistributedSummary(Summary):
    """:class:`~aomitsuba.bake.bake.Summary` plus the chunks that failed after retries."""

    workers: int = 0
    failed: dict[int, str] = field(default_factory=dict)  # chunk -> last error


def _motions(motions: dict) -> dict:
    return motions


def _error_text(future) -> str:
    if future.status == "error":
        e = future.exception()
        return str(e) if isinstance(e, AomitsubaError) else f"{type(e).__name__}: {e}"
    return f"task {future.status}"


def distributed_bake(character, motions: Sequence, out, spp: "int | Adaptive", seed: int = 0,
                     frames: str | None = None, sampler: str = DEFAULT_SAMPLER,
                     replicates: int = DEFAULT_REPLICATES, variant: str | None = None,
                     max_distance: float = math.inf, ground: bool = False,
                     chunk_frames: int = DEFAULT_CHUNK_FRAMES, *, client,
                     retries: int = DEFAULT_RETRIES,
                     progress: Callable[[Progress], None] | None = None) -> DistributedSummary:
    """:func:`~aomitsuba.bake.bake.bake` sharded over the Dask cluster of ``client``.

    Same arguments and same dataset, bit for bit; ``out`` must be a path every worker sees,
    and ``character`` must load by its name on every worker. Progress is reported after each
    chunk in completion order. If ``progress`` raises (or on Ctrl-C) the unstarted tasks are
    cancelled and the exception propagates; finished chunks stay and a rerun resumes.
    """
    if retries < 0:
        raise AomitsubaError(f"retries must be >= 0, got {retries}")
    settings = bake_settings(character, spp, seed, sampler, replicates, variant, max_distance, ground)
    with store_lock(out) as lock:   # the driver plans and owns the store; its workers write chunks
        return _bake_locked(character, motions, out, settings, frames, chunk_frames, client,
                            retries, progress, lock)


def _bake_locked(character, motions, out, settings, frames, chunk_frames, client, retries,
                 progress, lock) -> DistributedSummary:
    from distributed import as_completed
    p = plan(character, motions, Path(out).resolve(), settings, frames, chunk_frames)
    ds = p.dataset
    pending = ds.pending_chunks()
    done = int(ds.done_mask().sum())
    n_workers = len(client.scheduler_info()["workers"])
    t0 = time.perf_counter()
    frames_run = rays = 0
    failed: dict[int, str] = {}
    if progress is not None:
        progress(Progress(done, ds.n_frames, 0, 0, 0.0))
    if not pending:
        return DistributedSummary(str(ds.path), ds.n_frames, 0, 0, 0, 0.0, p.corrupt, n_workers, failed)
    # The motions enter the graph as a task's argument rather than by scatter: the scheduler
    # can then recompute them if every worker holding a copy dies.
    lock.check()
    run = uuid.uuid4().hex[:8]
    motions_f = client.submit(_motions, p.motions, key=f"aomitsuba-bake-{run}-motions", pure=False)
    futures = {client.submit(bake_chunk_task, str(ds.path), c, character.name, motions_f,
                             retries=retries, pure=False, key=f"aomitsuba-bake-{run}-chunk-{c}"): c
               for c in pending}
    try:
        for f in as_completed(futures):
            lock.check()   # lost (the lock file removed or replaced): the unstarted tasks are cancelled
            c = futures[f]
            if f.status == "finished":
                stats = f.result()
                frames_run += stats["frames"]
                rays += stats["rays"]
                done += stats["frames"]
            else:
                failed[c] = _error_text(f)
            if progress is not None:
                progress(Progress(done, ds.n_frames, frames_run, rays, time.perf_counter() - t0))
    finally:
        client.cancel(list(futures) + [motions_f])
    return DistributedSummary(str(ds.path), ds.n_frames, frames_run, len(pending) - len(failed),
                              rays, time.perf_counter() - t0, p.corrupt, n_workers,
                              dict(sorted(failed.items())))


# -- benchmark -----------------------------------------------------------------------------

def identical(a, b) -> bool:
    """Two datasets hold exactly the same finished frames in every per-frame array."""
    da, db = Dataset.open(a), Dataset.open(b)
    if da.arrays != db.arrays:
        return False
    for name in da.arrays:
        x, y = getattr(da, name), getattr(db, name)
        if x.shape != y.shape or not np.array_equal(x, y, equal_nan=x.dtype.kind == "f"):
            return False
    return True


def distributed_throughput(character: str = "procedural", frames: int = 32, spp: int = 64,
                           workers: int = 2, chunk_frames: int = 4, seed: int = 0) -> dict:
    """Bake throughput of a ``workers``-process LocalCluster against a single process.

    Both bake the same ``frames`` frames of the synthetic library at ``spp``; each side is
    warmed up first (Mitsuba import, scene, kernel compilation: one chunk per process on a
    throw-away dataset), so the timed runs compare steady-state baking. The cluster's start-up
    is reported separately. ``identical`` checks the two datasets bit for bit.

    Returns:
        dict: workers, frames, spp, vertices, cores, single / distributed {seconds,
        frames_per_second, rays_per_second}, startup_seconds, speedup, identical.
    """
    char = load_character(character)
    motion = synthesize(frames=frames, seed=seed)
    span = f"0:{frames}"
    warm = f"0:{min(frames, chunk_frames * workers)}"
    with tempfile.TemporaryDirectory(prefix="aomitsuba-bench-") as tmp:
        tmp = Path(tmp)
        bake(char, [motion], tmp / "warm1", spp, seed, warm, chunk_frames=chunk_frames)
        s1 = bake(char, [motion], tmp / "single", spp, seed, span, chunk_frames=chunk_frames)
        t = time.perf_counter()
        with connect(workers=workers) as client:
            startup = time.perf_counter() - t
            distributed_bake(char, [motion], tmp / "warmN", spp, seed, warm, chunk_frames=chunk_frames,
                             client=client)
            sn = distributed_bake(char, [motion], tmp / "dist", spp, seed, span,
                                  chunk_frames=chunk_frames, client=client)
        if sn.failed:
            raise AomitsubaError(f"benchmark bake failed on chunks {sorted(sn.failed)}")
        same = identical(tmp / "single", tmp / "dist")

    def side(s):
        return {"seconds": round(s.seconds, 3), "frames_per_second": round(s.frames_baked / s.seconds, 2),
                "rays_per_second": round(s.rays_per_second)}

    return {"workers": workers, "frames": frames, "spp": spp, "vertices": char.n_vertices,
            "character": character, "cores": os.cpu_count(), "single": side(s1),
            "distributed": side(sn), "startup_seconds": round(startup, 3),
            "speedup": round(s1.seconds / sn.seconds, 3), "identical": same}
