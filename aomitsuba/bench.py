"""``aomitsuba bench``: every headline figure in one run -> ``bench.json`` and ``bench.md``.

Each figure is measured in this run, and each ratio is taken against a peer measured in the
same run (interleaved where both are timed repeatedly), because the machine may be shared:

- bake rays/s (``vertex_ao`` end to end) against embreex tracing the same rays
  (:func:`aomitsuba.bake.benchmark.bench_rays`);
- GT noise against spp: mean abs error against a high-spp reference with its own seeds
  (:func:`aomitsuba.bake.benchmark.bench_noise`);
- adaptive sampling against fixed spp on the same frames: rays at equal mean abs error
  (:func:`aomitsuba.bake.benchmark.bench_adaptive`; the full study is ``scripts/bench_adaptive.py``);
- fit time of ``ClusteredAO(5, 5)``: on the dataset given (e.g. the 4130-frame training bake),
  else on a small bake made here (frames spread over the synthetic library, low spp; the frame
  count is reported, nothing is replicated to look bigger);
- evaluation frames/s, Dr.Jit and numpy on the same frames, and one GT bake frame at the GT spp
  against one model evaluation frame;
- model bytes per vertex (float32 state and the 8-bit ``.aoz`` file);
- Dask: a 2-worker ``LocalCluster`` bake against a single process
  (:func:`aomitsuba.bake.distributed.distributed_throughput`);
- the cuda variant's bake rays/s when a CUDA device is present (skipped with a note otherwise);
- peak memory (``getrusage`` maximum resident set size; no tracemalloc, which would slow the
  timed code) and the machine (CPU, cores, load average before and after, versions).
"""

from __future__ import annotations

import importlib.util
import json
import os
import platform
import resource
import statistics
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from rich.console import Console

from .errors import AomitsubaError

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


# -- measurements ----------------------------------------------------------------------------

def peak_rss_mib() -> float:
    """Maximum resident set size of this process so far (MiB). Not of its children: a child's
    ru_maxrss starts from its parent's at fork, so it says nothing about the Dask workers."""
    kib = 1024.0 if sys.platform != "darwin" else 1024.0 ** 2  # ru_maxrss: KiB on Linux, bytes on macOS
    return round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / kib, 1)


def machine_info() -> dict:
    """CPU model, cores, Dr.Jit threads, platform and the versions that matter for speed."""
    import drjit as dr
    import mitsuba as mi
    import sklearn

    from .bake.benchmark import cpu_model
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

    from .bake.ao import has_cuda_backend
    return "cuda_ad_rgb" in mi.variants() and has_cuda_backend()


def time_eval(model, features: np.ndarray, repeats: int) -> dict:
    """Frames/s of ``predict`` with each backend on features [F,P], interleaved, median of
    ``repeats`` passes after one warm-up pass (which compiles the Dr.Jit kernel); blending
    weights included. Also the largest |drjit - numpy| (they must agree to 1e-5)."""
    from .model.evaluate import predict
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
    from .bake.bake import bake
    from .bake.benchmark import LIBRARY_FRAMES
    from .model.data import load_training_data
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

    from .bake import ao
    from .bake.benchmark import bench_rays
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


def run_bench(out, character: str = "makehuman", dataset=None, quick: bool = False,
              command: str = "aomitsuba bench", console: Console | None = None) -> dict:
    """Measure everything (sizes: :data:`QUICK` or :data:`FULL`), write ``out/bench.json`` and
    ``out/bench.md`` atomically, return the report dict."""
    from .bake import ao
    from .bake.benchmark import LIBRARY_FRAMES, bench_adaptive, bench_noise, bench_rays, equivalent_fixed
    from .bake.distributed import distributed_throughput
    from .character import load_character
    from .export.aoz import aoz_bytes, write_atomic
    from .model import ClusteredAO
    from .model.io import model_bytes
    from .motion.features import pose_features
    from .motion.synth import synthesize

    console = console or Console(stderr=True)
    plan = QUICK if quick else FULL
    if importlib.util.find_spec("embreex") is None:  # the peer tracer
        raise AomitsubaError("aomitsuba bench needs embreex, the peer tracer "
                             "(pip install 'aomitsuba[dev]')")
    if dataset is not None and not Path(dataset).exists():
        raise AomitsubaError(f"{dataset}: no such dataset")
    out = Path(out)
    load_before = os.getloadavg()
    t_start = time.perf_counter()
    variant = ao.resolve_variant()
    if variant.startswith("cuda"):  # CPU figures first; cuda has its own section
        variant = ao.resolve_variant("llvm_ad_rgb")
    seconds, memory = {}, {}

    def section(name: str, text: str):
        console.rule(f"[bold]{text}[/]  ({time.perf_counter() - t_start:.0f} s)")
        return name, time.perf_counter()

    def done(tag) -> None:
        name, t = tag
        seconds[name] = round(time.perf_counter() - t, 2)
        memory[name] = peak_rss_mib()

    tag = section("setup", "character and motion")
    char = load_character(character)
    motion = synthesize(LIBRARY_FRAMES, seed=0)
    # frames spread over the library (its classes come in blocks)
    spread = lambda k: np.linspace(0, LIBRARY_FRAMES - 1, k + 2)[1:-1].round().astype(int)  # noqa: E731
    console.print(f"{char.name}: {char.n_vertices:,} vertices, {len(char.faces):,} triangles; "
                  f"{'quick' if quick else 'full'} run, variant {variant}")
    done(tag)

    tag = section("rays", f"bake rays/s vs embreex ({plan.gt_spp} spp)")
    rays = bench_rays(char, motion, spread(plan.ray_frames), plan.gt_spp, plan.ray_repeats)
    console.print(f"bake {rays['bake_rays_per_s'] / 1e6:.1f} M rays/s, embreex "
                  f"{rays['embreex_rays_per_s'] / 1e6:.1f} M rays/s: {rays['ratio_bake_vs_embreex']:.2f}x")
    done(tag)

    tag = section("noise", f"GT noise against spp (reference {plan.noise_ref_spp} spp)")
    noise = bench_noise(char, motion, spread(plan.noise_frames), plan.noise_vertices, plan.noise_spps,
                        plan.noise_ref_spp, plan.noise_seeds, samplers=plan.noise_samplers,
                        replicate_study=())
    gt_mae = {s: {str(r["spp"]): r["mean_abs_error"] for r in sorted(noise["rows"], key=lambda r: r["spp"])
                  if r["sampler"] == s} for s in plan.noise_samplers}
    console.print(f"{GT_SAMPLER}: " + ", ".join(f"{k} spp {v:.5f}" for k, v in gt_mae[GT_SAMPLER].items()))
    done(tag)

    tag = section("adaptive", "adaptive sampling against fixed spp")
    adaptive = bench_adaptive(char, {"synthetic": (motion, spread(plan.adaptive_frames))}, plan.noise_vertices,
                              plan.adaptive_spps, plan.adaptive_targets, plan.noise_ref_spp,
                              *plan.adaptive_spp_range)["sets"]["synthetic"]
    for row in adaptive["rows"]:
        if row["kind"] == "adaptive":
            row["fixed_rays_at_equal_mae"] = equivalent_fixed(adaptive["rows"], "mean_abs_error", row["mean_abs_error"])
            eq = row["fixed_rays_at_equal_mae"]
            console.print(f"adaptive E={row['target_error']}: {row['rays_per_frame'] / 1e6:.1f} M rays/frame; "
                          "fixed for its mean abs error: " + ("out of range" if eq is None else f"{eq / 1e6:.1f} M"))
    done(tag)

    tag = section("fit", "fit ClusteredAO(5, 5)")
    with tempfile.TemporaryDirectory(prefix="aomitsuba-bench-") as work:
        x, a, seq, data = fit_data(char, motion, dataset, plan, Path(work))
    t, c = time.perf_counter(), time.process_time()
    model = ClusteredAO(n_clusters=5, n_dims=5).fit(x, a, groups=seq)
    fit_s, fit_cpu = time.perf_counter() - t, time.process_time() - c
    console.print(f"{data['frames']} frames x {a.shape[1]:,} vertices ({data['source']}): {fit_s:.2f} s")
    del a
    done(tag)

    tag = section("eval", "model evaluation: Dr.Jit vs numpy")
    if dataset is not None:
        feats = x[np.linspace(0, len(x) - 1, min(plan.eval_frames, len(x))).round().astype(int)]
    else:  # poses of the library the model has not necessarily seen, as the bake computes them
        idx = np.linspace(0, LIBRARY_FRAMES - 1, plan.eval_frames).round().astype(int)
        feats = pose_features(motion.subset(idx))
    ev = time_eval(model, np.ascontiguousarray(feats, np.float32), plan.eval_repeats)
    fps, fps_np = ev["frames_per_s"]["drjit"], ev["frames_per_s"]["numpy"]
    gt_frame_s = rays["bake_seconds_per_frame_ao_only"]
    console.print(f"Dr.Jit {fps:,.0f} frames/s, numpy {fps_np:,.0f} frames/s; one GT frame "
                  f"({plan.gt_spp} spp) = {gt_frame_s * fps:,.0f} model frames")
    mb = model_bytes(model)
    u8 = len(aoz_bytes(model, "u8"))
    done(tag)

    tag = section("dask", f"Dask: {plan.dask_workers}-worker LocalCluster vs one process")
    dask = distributed_throughput(char.name, frames=plan.dask_frames, spp=plan.dask_spp,
                                  workers=plan.dask_workers, chunk_frames=plan.dask_chunk_frames)
    console.print(f"speedup {dask['speedup']:.2f}x, identical datasets: {dask['identical']}")
    done(tag)

    tag = section("cuda", "cuda variant")
    cuda = bench_cuda(char, motion, spread(plan.ray_frames), plan)
    console.print(cuda.get("skipped") or f"cuda bake {cuda['bake_rays_per_s'] / 1e6:.1f} M rays/s")
    done(tag)

    V = char.n_vertices
    report = {
        "command": command, "quick": quick, "plan": asdict(plan),
        "generated_utc": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "character": {"name": char.name, "vertices": V, "faces": int(len(char.faces)),
                      "hash": char.content_hash},
        "bake_rays_per_s": rays["bake_rays_per_s"], "embreex_rays_per_s": rays["embreex_rays_per_s"],
        "bake_vs_embreex": rays["ratio_bake_vs_embreex"], "rays": rays,
        "gt_mae_by_spp": gt_mae,
        "gt_noise": {k: noise[k] for k in ("frames", "vertices", "reference_spp", "reference_mean_std_error",
                                           "reference_rms_std_error", "seeds", "rows")},
        "adaptive": adaptive,
        "fit_seconds": fit_s, "fit_cpu_seconds": fit_cpu,
        "fit": {"model": "ClusteredAO(n_clusters=5, n_dims=5)", "frames": data["frames"], "vertices": V,
                "data": data["source"], "data_spp": data["spp"], "data_bake_seconds": data["bake_seconds"],
                "groups": int(len(np.unique(seq)))},
        "eval_frames_per_s": fps, "eval_frames_per_s_numpy": fps_np, "eval_drjit_vs_numpy": fps / fps_np,
        "eval": ev,
        "gt_frame_seconds": gt_frame_s, "gt_frame_spp": plan.gt_spp,
        "eval_vs_gt_frame": gt_frame_s * fps, "eval_vs_gt_frame_numpy": gt_frame_s * fps_np,
        "model_bytes": mb, "model_bytes_per_vertex": mb / V,
        "aoz_u8_bytes": u8, "aoz_u8_bytes_per_vertex": u8 / V,
        "dask": dask, "dask_speedup": dask["speedup"],
        "cuda": cuda,
        "peak_rss_mib": peak_rss_mib(),
        "peak_rss_mib_after": memory, "section_seconds": seconds,
        "seconds": round(time.perf_counter() - t_start, 1),
        "machine": {**machine_info(), "variant": variant,
                    "load_before": [round(v, 2) for v in load_before],
                    "load_after": [round(v, 2) for v in os.getloadavg()]},
    }
    write_atomic(out / "bench.json", json.dumps(report, indent=1, allow_nan=False).encode())
    write_atomic(out / "bench.md", markdown(report).encode())
    console.print(f"wrote {out / 'bench.json'} and {out / 'bench.md'} ({report['seconds']:.0f} s)")
    return report


# -- report ------------------------------------------------------------------------------------

def _m(x: float) -> str:
    return f"{x / 1e6:.1f} M"


def markdown(r: dict) -> str:
    """bench.md from the report dict."""
    m, ry, ch, fit, ev, dk = r["machine"], r["rays"], r["character"], r["fit"], r["eval"], r["dask"]
    nz = r["gt_noise"]
    L = [f"# aomitsuba bench ({ch['name']}{', quick' if r['quick'] else ''})", "",
         f"Command: `{r['command']}`  ", f"Generated {r['generated_utc']} in {r['seconds']:.0f} s.  ",
         f"Machine: {m['cpu']}, {m['cores']} cores, Dr.Jit {m['drjit_threads']} threads; Mitsuba "
         f"{m['mitsuba']} ({m['variant']}), Dr.Jit {m['drjit']}, numpy {m['numpy']}, embreex {m['embreex']}.  ",
         f"Load average (1/5/15 min) before: {' / '.join(map(str, m['load_before']))}, after: "
         f"{' / '.join(map(str, m['load_after']))}. The machine is shared, so absolute timings vary "
         "with the other jobs; every ratio is against a peer measured in the same run.  ",
         f"Character: {ch['name']}, {ch['vertices']:,} vertices, {ch['faces']:,} triangles.", "",
         "| figure | value | peer (same run) | ratio |", "|---|---:|---:|---:|",
         f"| bake rays/s (`vertex_ao` end to end, {ry['spp']} spp) | {_m(r['bake_rays_per_s'])} | "
         f"embreex, same rays, 1 thread: {_m(r['embreex_rays_per_s'])} | {r['bake_vs_embreex']:.2f}x |",
         f"| Mitsuba `ray_test` alone, same rays | {_m(ry['trace_only_rays_per_s'])} | embreex | "
         f"{ry['ratio_trace_vs_embreex']:.2f}x |",
         f"| fit ClusteredAO(5, 5), {fit['frames']:,} frames x {fit['vertices']:,} vertices | "
         f"{r['fit_seconds']:.2f} s ({r['fit_cpu_seconds']:.2f} CPU s) | | |",
         f"| model evaluation, Dr.Jit (LLVM) | {r['eval_frames_per_s']:,.0f} frames/s | numpy: "
         f"{r['eval_frames_per_s_numpy']:,.0f} frames/s | {r['eval_drjit_vs_numpy']:.2f}x |",
         f"| one GT bake frame ({r['gt_frame_spp']} spp, AO only) vs one model frame (Dr.Jit) | "
         f"{r['gt_frame_seconds'] * 1e3:.0f} ms | {1e3 / r['eval_frames_per_s']:.3f} ms | "
         f"{r['eval_vs_gt_frame']:,.0f}x |",
         f"| same, numpy evaluation | | {1e3 / r['eval_frames_per_s_numpy']:.3f} ms | "
         f"{r['eval_vs_gt_frame_numpy']:,.0f}x |",
         f"| model size, float32 state | {r['model_bytes_per_vertex']:.1f} B/vertex | | |",
         f"| model size, `.aoz` u8 file | {r['aoz_u8_bytes_per_vertex']:.1f} B/vertex | float32 state | "
         f"{r['aoz_u8_bytes'] / r['model_bytes']:.2f}x |",
         f"| Dask bake, {dk['workers']}-worker LocalCluster ({dk['frames']} frames, {dk['spp']} spp) | "
         f"{dk['distributed']['frames_per_second']:.2f} frames/s | one process: "
         f"{dk['single']['frames_per_second']:.2f} frames/s | {dk['speedup']:.2f}x |",
         f"| peak memory (max RSS) | {r['peak_rss_mib']:,.0f} MiB | | |", ""]
    L += ["## GT noise against spp", "",
          f"Mean abs error per vertex against a {nz['reference_spp']}-spp reference (its own seed "
          f"stream) on {nz['vertices']} random vertices of each of {len(nz['frames'])} library frame(s) "
          f"{nz['frames']}, {len(nz['seeds'])} seed(s), K = 4 replicates. The reference's own mean "
          f"standard error is {nz['reference_mean_std_error']:.5f}: errors within a few times that are "
          "limited by the reference, not resolved below it.", "",
          "| spp | " + " | ".join(r["gt_mae_by_spp"]) + " |", "|---:|" + "---:|" * len(r["gt_mae_by_spp"])]
    spps = sorted({int(s) for v in r["gt_mae_by_spp"].values() for s in v})
    for s in spps:
        L.append(f"| {s} | " + " | ".join(f"{v[str(s)]:.5f}" for v in r["gt_mae_by_spp"].values()) + " |")
    ad = r["adaptive"]
    L += ["", "## Adaptive sampling against fixed spp", "",
          f"Frame(s) {ad['frames']}, whole mesh baked, errors on the noise vertices against the same reference; "
          "rays count the adaptive pilot. Full study: `python scripts/bench_adaptive.py` "
          "(reports/bench_adaptive.md).", "",
          "| bake | rays/frame | s/frame | mean abs error | fixed rays for that error |", "|---|---:|---:|---:|---:|"]
    for row in ad["rows"]:
        name = f"fixed {row['spp']}" if row["kind"] == "fixed" else f"adaptive E={row['target_error']}"
        eq = row.get("fixed_rays_at_equal_mae")
        L.append(f"| {name} | {_m(row['rays_per_frame'])} | {row['seconds_per_frame']:.3f} | "
                 f"{row['mean_abs_error']:.5f} | {'' if row['kind'] == 'fixed' else ('out of range' if eq is None else _m(eq))} |")
    L += ["", "## Details", "",
          f"- Rays: {len(ry['frames'])} frame(s) {ry['frames']} of the synthetic library, "
          f"{ry['rays_per_frame']:,} rays per frame, median of {ry['repeats_per_frame']} interleaved "
          f"repeats; Mitsuba {ry['mitsuba_threads']} threads, embreex's Python API 1 thread. Per CPU "
          f"second: bake {_m(ry['bake_rays_per_cpu_s'])}, embreex {_m(ry['embreex_rays_per_cpu_s'])} "
          f"({ry['ratio_per_cpu_s_bake_vs_embreex']:.2f}x). Occlusion agreement on the same rays: "
          f"{100 * ry['occlusion_agreement_mitsuba_vs_embreex']:.4f} %.",
          f"- Fit data: {fit['data']} ({fit['frames']:,} frames"
          + (f", {fit['data_spp']} spp" if fit["data_spp"] else "")
          + (f", baked in {fit['data_bake_seconds']:.1f} s" if fit["data_bake_seconds"] is not None else "")
          + f"); ridge lambdas by CV over {fit['groups']} sequences.",
          f"- Evaluation: {ev['frames']:,} frames per pass, median of {ev['repeats']} interleaved "
          f"passes after a warm-up, blending weights included; max |Dr.Jit - numpy| "
          f"{ev['max_abs_diff_drjit_vs_numpy']:.1e}. The GT frame is `vertex_ao` alone (no skinning), "
          "the model frame likewise.",
          f"- Model bytes: `aomitsuba.model.io.model_bytes` {r['model_bytes']:,} B; `.aoz` u8 "
          f"{r['aoz_u8_bytes']:,} B.",
          f"- Dask: start-up {dk['startup_seconds']:.1f} s (not in the rate), both sides warmed up; "
          f"the two datasets are {'bit-identical' if dk['identical'] else '**NOT identical**'}. The "
          f"{dk['workers']} workers share the {dk['cores']} cores the single process uses (Dr.Jit "
          "threads split between them), so any gain comes from one worker's serial Python work "
          "(skinning, chunk writes) overlapping the other's tracing; the point is the path to many "
          "machines.",
          "- CUDA: " + (r["cuda"]["skipped"] if "skipped" in r["cuda"] else
                        f"bake {_m(r['cuda']['bake_rays_per_s'])} rays/s, embreex (CPU) "
                        f"{_m(r['cuda']['embreex_rays_per_s'])}: {r['cuda']['ratio_bake_vs_embreex']:.2f}x."),
          "- Peak RSS after each section (MiB): " + ", ".join(f"{k} {v:,.0f}" for k, v in r["peak_rss_mib_after"].items())
          + " (this process; the Dask workers are not included).",
          "- Section seconds: " + ", ".join(f"{k} {v:.1f}" for k, v in r["section_seconds"].items()) + ".", ""]
    return "\n".join(L)

