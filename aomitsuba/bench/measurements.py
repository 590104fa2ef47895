"""The bench's own measurements, beside the bake stage's (:mod:`aomitsuba.bake.benchmark`): peak
memory, the machine, CUDA presence, model evaluation frames/s (Dr.Jit and numpy interleaved),
the fit timing's training data, and the cuda variant's bake rays/s.

``peak_rss_mib`` is ``getrusage``'s maximum resident set size of this process (no tracemalloc,
which would slow the timed code); each timing that has a peer takes it in the same run.
"""

from __future__ import annotations

import os
import platform
import resource
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import sklearn

from ..bake import ao
from ..bake.ao import has_cuda_backend
from ..bake.bake import bake
from ..bake.benchmark import LIBRARY_FRAMES, bench_rays, cpu_model
from ..errors import AomitsubaError
from ..model.data import load_training_data
from ..model.evaluate import predict
from .plan import BenchPlan


def peak_rss_mib() -> float:
    """Maximum resident set size of this process so far (MiB). Not of its children: a child's
    ru_maxrss starts from its parent's at fork, so it says nothing about the Dask workers."""
    kib = 1024.0 if sys.platform != "darwin" else 1024.0 ** 2  # ru_maxrss: KiB on Linux, bytes on macOS
    return round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / kib, 1)


def machine_info() -> dict:
    """CPU model, cores, Dr.Jit threads, platform and the versions that matter for speed."""
    import drjit as dr
    import mitsuba as mi
    try:
        import embreex
        embreex_version = getattr(embreex, "__version__", "?")
    except ImportError:
        embreex_version = None
    return {"cpu": cpu_model(), "cores": os.cpu_count(), "drjit_threads": int(dr.thread_count()),
            "platform": platform.platform(), "python": platform.python_version(),
            "mitsuba": mi.__version__, "drjit": dr.__version__, "numpy": np.__version__,
            "scikit_learn": sklearn.__version__, "embreex": embreex_version,
            "cuda": has_cuda()}


def has_cuda() -> bool:
    """A CUDA device that Dr.Jit can use and Mitsuba's cuda_ad_rgb variant."""
    import mitsuba as mi

    return "cuda_ad_rgb" in mi.variants() and has_cuda_backend()


def time_eval(model, features: np.ndarray, repeats: int) -> dict:
    """Frames/s of ``predict`` with each backend on features [F,P], interleaved, median of
    ``repeats`` passes after one warm-up pass (which compiles the Dr.Jit kernel); blending
    weights included. Also the largest |drjit - numpy| (they must agree to 1e-5)."""
    backends = ("drjit", "numpy")
    out = {b: predict(model, features, backend=b) for b in backends}
    diff = float(np.abs(out["drjit"] - out["numpy"]).max())
    del out
    times = {b: [] for b in backends}
    for _ in range(repeats):
        for b in backends:
            t = time.perf_counter()
            predict(model, features, backend=b)
            times[b].append(time.perf_counter() - t)
    fps = {b: len(features) / statistics.median(times[b]) for b in backends}
    return {"frames": int(len(features)), "repeats": repeats, "frames_per_s": fps,
            "max_abs_diff_drjit_vs_numpy": diff}


def fit_data(character, motion, dataset, plan: BenchPlan, work: Path) -> tuple:
    """Training data for the fit timing: the dataset at ``dataset``, or a bake made here of
    ``plan.fit_frames`` frames spread over ``motion`` at ``plan.fit_spp``.

    Returns:
        (features [F,P], ao [F,V], sequence [F], info dict).
    """
    if dataset is not None:
        x, a, _, _, seq, meta = load_training_data(dataset)
        if meta.get("character") not in (None, character.name):
            raise AomitsubaError(f"{dataset}: a dataset of {meta['character']!r}, the bench runs on "
                                 f"{character.name!r} (pass --character {meta['character']})")
        if meta.get("character_hash") not in (None, character.content_hash) \
                or meta["n_vertices"] != character.n_vertices:
            raise AomitsubaError(f"{dataset}: baked from another version of {character.name!r} "
                                 f"(hash {meta.get('character_hash')}, {meta['n_vertices']} vertices; "
                                 f"loaded: {character.content_hash}, {character.n_vertices})")
        return x, a, seq, {"source": str(dataset), "frames": int(len(a)), "spp": meta.get("spp"),
                           "bake_seconds": None}
    stride = max(1, LIBRARY_FRAMES // plan.fit_frames)
    s = bake(character, [motion], work / "fit", plan.fit_spp, frames=f"0:{LIBRARY_FRAMES}:{stride}")
    x, a, _, _, seq, meta = load_training_data(work / "fit")
    return x, a, seq, {"source": f"baked here: frames 0:{LIBRARY_FRAMES}:{stride} of the synthetic library",
                       "frames": int(len(a)), "spp": plan.fit_spp, "bake_seconds": round(s.seconds, 3)}


def bench_cuda(character, motion, frames, plan: BenchPlan) -> dict:
    """Bake rays/s in the cuda_ad_rgb variant against embreex (same run), or why it was skipped.
    The Mitsuba variant is restored afterwards."""
    import mitsuba as mi

    if not has_cuda():
        return {"skipped": "no CUDA device (Dr.Jit has no CUDA backend on this machine)"}
    before = mi.variant()
    try:
        ao.resolve_variant("cuda_ad_rgb")
        r = bench_rays(character, motion, frames, plan.gt_spp, plan.ray_repeats)
    finally:
        ao.resolve_variant(before)
    return {"variant": "cuda_ad_rgb", **{k: r[k] for k in (
        "spp", "frames", "bake_rays_per_s", "trace_only_rays_per_s", "embreex_rays_per_s",
        "ratio_bake_vs_embreex", "bake_seconds_per_frame_ao_only",
        "occlusion_agreement_mitsuba_vs_embreex")},
            "note": "model evaluation's Dr.Jit path is LLVM (CPU) only"}
