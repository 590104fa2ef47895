"""Sizes of an ``aomitsuba bench`` run: :class:`BenchPlan`, the full run :data:`FULL` and the
seconds-long :data:`QUICK` one (tests, ``--quick``)."""

from __future__ import annotations

from dataclasses import dataclass

GT_SAMPLER = "sobol"  # the bake's default sampler: gt_mae_by_spp's first entry


@dataclass(frozen=True)
class BenchPlan:
    """Sizes of a bench run (frames are library frame counts unless stated)."""

    ray_frames: int = 3            # frames for rays/s; each timed ray_repeats times per tracer
    ray_repeats: int = 3
    gt_spp: int = 1024             # spp of the GT bake frame (rays/s and eval_vs_gt_frame)
    noise_frames: int = 4
    noise_vertices: int = 3000     # random vertices per frame for the noise figures
    noise_spps: tuple = (64, 256, 1024, 4096)
    noise_ref_spp: int = 16384
    noise_samplers: tuple = (GT_SAMPLER, "independent")
    noise_seeds: tuple = (0, 1)
    adaptive_frames: int = 1       # frames of the adaptive-vs-fixed comparison
    adaptive_spps: tuple = (512, 1024, 2048)
    adaptive_targets: tuple = (0.0035,)  # scripts/bench_adaptive.py's headline target
    adaptive_spp_range: tuple = (64, 8192)
    fit_frames: int = 516          # frames of the on-the-fly bake when no dataset is given
    fit_spp: int = 16
    eval_frames: int = 2048
    eval_repeats: int = 5
    dask_workers: int = 2
    dask_frames: int = 48
    dask_spp: int = 64
    dask_chunk_frames: int = 4


FULL = BenchPlan()
QUICK = BenchPlan(ray_frames=1, ray_repeats=1, gt_spp=64, noise_frames=1, noise_vertices=200,
                  noise_spps=(16, 64, 256), noise_ref_spp=4096, noise_seeds=(0,),
                  adaptive_spps=(32, 64, 128), adaptive_targets=(0.02,), adaptive_spp_range=(16, 256), fit_frames=40, fit_spp=8,
                  eval_frames=64, eval_repeats=2, dask_frames=8, dask_spp=16, dask_chunk_frames=2)
