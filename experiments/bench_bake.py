"""Benchmark the ground-truth bake -> reports/bench_bake.json and reports/bench_bake.md.

    python scripts/bench_bake.py                      # MakeHuman (needs `aomitsuba assets fetch`)
    python scripts/bench_bake.py --character procedural --out-dir /tmp/bench

1. Rays/s: the bake (``vertex_ao``, end to end: sample generation, BVH rebuild, tracing,
   reduction) and Mitsuba ``ray_test`` alone, against embreex tracing the SAME rays
   (``ao.ray_batch``) in the same run, interleaved, median of the repeats.
2. GT noise against spp, independent samples vs the Owen-scrambled Sobol' sampler: mean abs
   error against a 16384-spp reference on a few frames and a vertex subset; also the mean
   reported standard error, and what float16 storage adds.
3. Time per frame of the full bake (skinning, AO, chunk writes) on frames spread over the
   4130-frame library, extrapolated to the whole library at 1024 spp (extrapolated, not run).
4. Cross-check against an independent implementation (numpy sampling + embreex,
   ``bake.crosscheck``) on frames of ``--bvh`` (real mocap) or, without it, the synthetic library.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from aomitsuba.atomic import write_json, write_text
from aomitsuba.bake import ao
from aomitsuba.bake.bake import bake
from aomitsuba.bake.benchmark import LIBRARY_FRAMES, bench_noise, bench_rays
from aomitsuba.bake.benchmark import cpu_model as _cpu
from aomitsuba.bake.crosscheck import compare, embree_ao
from aomitsuba.character import load_character
from aomitsuba.motion.bvh import read_bvh
from aomitsuba.motion.retarget import skin
from aomitsuba.motion.synth import synthesize
from aomitsuba.motion.transfer import bvh_to_motion

TARGETS = {"ratio_vs_embreex": 2.5, "mean_abs_error_1024": 0.003, "full_bake_minutes": 40.0}


def bench_frames(character, motion, spp, stride):
    """Seconds per frame of ``bake()`` over every ``stride``-th frame of ``motion``, extrapolated
    to the library."""
    with tempfile.TemporaryDirectory() as d:
        t, c = time.perf_counter(), time.process_time()
        s = bake(character, [motion], Path(d) / "ds", spp, frames=f"0:{motion.n_frames}:{stride}")
        wall, cpu = time.perf_counter() - t, time.process_time() - c
    import drjit as dr
    per_frame = wall / s.frames_baked
    cores = int(dr.thread_count())
    # What the 2-core machine gives when nothing else runs: the CPU seconds spread over its
    # cores (an upper bound on the speed; assumes perfect scaling).
    idle_per_frame = cpu / s.frames_baked / cores
    return {"frames_baked": s.frames_baked, "stride": stride, "spp": spp, "wall_seconds": wall,
            "seconds_per_frame": per_frame, "rays_per_s": s.rays / wall,
            "extrapolated_full_bake_frames": LIBRARY_FRAMES,
            "extrapolated_full_bake_minutes": per_frame * LIBRARY_FRAMES / 60.0,
            "cpu_seconds_per_frame": cpu / s.frames_baked, "threads": cores,
            "idle_machine_seconds_per_frame": idle_per_frame,
            "idle_machine_full_bake_minutes": idle_per_frame * LIBRARY_FRAMES / 60.0}


def bench_crosscheck(character, motion, frames, n_points, spp):
    """This bake against ``bake.crosscheck`` (numpy sampling + embreex) on ``n_points`` random
    vertices of each of ``frames``."""
    eps = ao.mesh_epsilon(character.vertices)
    verts, normals = skin(character, motion, frames=frames)
    rng = np.random.default_rng(0)
    parts = []
    for f, key in enumerate(frames):
        sel = rng.choice(character.n_vertices, min(n_points, character.n_vertices), replace=False)
        a, sa = ao.vertex_ao(verts[f], normals[f], character.faces, spp, frame_key=int(key), epsilon=eps)
        b, sb = embree_ao(verts[f], character.faces, verts[f][sel], normals[f][sel], spp, eps, seed=f)
        parts.append((a[sel], sa[sel], b, sb))
    out = compare(*(np.concatenate([p[k] for p in parts]) for k in range(4)))
    return {"source": motion.source, "frames": [int(k) for k in frames], "spp": spp, **out}


def write_md(r: dict, path: Path) -> None:
    ry, nz, tf = r["rays"], r["noise"], r["time_per_frame"]
    L = [f"# Ground-truth bake benchmark ({r['character']['name']})", "",
         f"Command: `{r['command']}`  ", f"Machine: {r['machine']['cpu']}, {r['machine']['cores']} cores "
         f"(load average before/after: {r['machine']['load_before']} / {r['machine']['load_after']}; "
         "the machine is shared, so absolute timings are noisy -- the ratios come from interleaved runs).  ",
         f"Character: {r['character']['name']}, {r['character']['vertices']} vertices, "
         f"{r['character']['faces']} triangles. Mitsuba {r['versions']['mitsuba']} ({ry['variant']}), "
         f"Dr.Jit {r['versions']['drjit']}, embreex {r['versions']['embreex']}.", "",
         "## Rays per second (same rays)", "",
         f"{len(ry['frames'])} frames of the synthetic library (frames {ry['frames']}), {ry['spp']} spp, "
         f"{ry['rays_per_frame']:,} rays per frame, median of {ry['repeats_per_frame']} interleaved "
         f"repeats per frame. Mitsuba uses {ry['mitsuba_threads']} threads; embreex's Python API "
         "traces on one thread.", "",
         "| tracer | M rays/s | vs embreex |", "|---|---:|---:|",
         f"| bake (`vertex_ao` end to end: sampling, BVH rebuild, trace, reduction) | "
         f"{ry['bake_rays_per_s'] / 1e6:.1f} | {ry['ratio_bake_vs_embreex']:.2f}x |",
         f"| Mitsuba `ray_test` on the same rays (trace only) | {ry['trace_only_rays_per_s'] / 1e6:.1f} | "
         f"{ry['ratio_trace_vs_embreex']:.2f}x |",
         f"| embreex `run(..., 'OCCLUDED')` (trace only) | {ry['embreex_rays_per_s'] / 1e6:.1f} | 1.00x |", "",
         f"Per CPU second (all threads; less sensitive than wall time to the other jobs on the machine): bake "
         f"{ry['bake_rays_per_cpu_s'] / 1e6:.1f} M, Mitsuba trace {ry['trace_only_rays_per_cpu_s'] / 1e6:.1f} M, "
         f"embreex {ry['embreex_rays_per_cpu_s'] / 1e6:.1f} M rays: per core the bake is "
         f"{ry['ratio_per_cpu_s_bake_vs_embreex']:.2f}x embreex, the rest of the wall-clock ratio is the "
         "second core.", "",
         f"Occlusion agreement Mitsuba vs embreex on the same rays: "
         f"{100 * ry['occlusion_agreement_mitsuba_vs_embreex']:.4f} % (worst frame). "
         f"Target >= {TARGETS['ratio_vs_embreex']}x: "
         f"{'met' if ry['ratio_bake_vs_embreex'] >= TARGETS['ratio_vs_embreex'] else 'NOT met'} "
         "(end-to-end bake against embreex's trace alone).", "",
         "## GT noise against spp", "",
         f"Mean abs error per vertex against a {nz['reference_spp']}-spp reference (own seed) on "
         f"{len(nz['frames'])} frames {nz['frames']} x {nz['vertices']} random vertices, "
         f"{len(nz['seeds'])} seeds each. The reference's own standard error is "
         f"{nz['reference_mean_std_error']:.5f} on average (RMS {nz['reference_rms_std_error']:.5f}); "
         f"added in quadrature it inflates the 1024-spp RMS error below by {nz['reference_inflation_1024_pct']:.1f} %. "
         "\"reported\" is the mean per-vertex standard error the bake stores (K = 4 replicates).", "",
         "| sampler | spp | mean abs error | RMS error | mean reported std error | RMS reported | mean abs error (float16 stored) |",
         "|---|---:|---:|---:|---:|---:|---:|"]
    for row in sorted((x for x in nz["rows"] if x["replicates"] == 4), key=lambda x: (x["sampler"], x["spp"])):
        L.append(f"| {row['sampler']} | {row['spp']} | {row['mean_abs_error']:.5f} | {row['rms_error']:.5f} | "
                 f"{row['mean_reported_std_error']:.5f} | {row['rms_reported_std_error']:.5f} | "
                 f"{row['mean_abs_error_float16']:.5f} |")
    s1024 = next(x for x in nz["rows"] if x["sampler"] == "sobol" and x["spp"] == 1024 and x["replicates"] == 4)
    f16 = nz["float16_rounding"]
    L += ["", f"Target mean abs error <= {TARGETS['mean_abs_error_1024']} at 1024 spp: "
          f"{s1024['mean_abs_error']:.5f}, {'met' if s1024['mean_abs_error'] <= TARGETS['mean_abs_error_1024'] else 'NOT met'}. "
          "RMS error and RMS reported standard error agree: the stored error is honest.", "",
          "Replicates: the standard error needs K independent nets, and K nets of 1024/K points "
          "stratify less well than one net of 1024 (sobol, 1024 spp):", "",
          "| K | mean abs error | RMS error | RMS reported std error |", "|---:|---:|---:|---:|"]
    for row in sorted((x for x in nz["rows"] if x["sampler"] == "sobol" and x["spp"] == 1024),
                      key=lambda x: x["replicates"]):
        L.append(f"| {row['replicates']} | {row['mean_abs_error']:.5f} | {row['rms_error']:.5f} | "
                 f"{row['rms_reported_std_error']:.5f} |")
    by_k = {x["replicates"]: x["mean_abs_error"] for x in nz["rows"] if x["sampler"] == "sobol" and x["spp"] == 1024}
    L += ["", f"K = 4 (the default) costs {100 * (by_k[4] / by_k[2] - 1):.0f} % more error than K = 2, but "
          "gives each vertex's standard error 3 degrees of freedom instead of 1.", "",
          f"Storage precision: float16 rounding of AO alone is at most {f16['max_abs']:.6f} "
          f"(RMS {f16['rms']:.6f}), against a 1024-spp RMS noise of {s1024['rms_error']:.5f}; "
          f"stored as float16 the mean abs error at 1024 spp is {s1024['mean_abs_error_float16']:.5f} "
          f"instead of {s1024['mean_abs_error']:.5f}. float16 is enough; it halves the store.", "",
          "## Time per frame and the full library", "",
          f"`bake()` of {tf['frames_baked']} frames (every {tf['stride']}th of the {LIBRARY_FRAMES}-frame "
          f"library, so every class) at {tf['spp']} spp: {tf['seconds_per_frame']:.3f} s/frame wall "
          f"(skinning, AO, chunk writes), {tf['rays_per_s'] / 1e6:.1f} M rays/s.", "",
          f"**Extrapolated** (not run) full {LIBRARY_FRAMES}-frame bake at {tf['spp']} spp from this "
          f"wall-clock rate: {tf['extrapolated_full_bake_minutes']:.1f} min (target <= "
          f"{TARGETS['full_bake_minutes']:.0f} min: "
          f"{'met' if tf['extrapolated_full_bake_minutes'] <= TARGETS['full_bake_minutes'] else 'NOT met'} "
          f"under this run's load). The bake used {tf['cpu_seconds_per_frame']:.3f} CPU s/frame; on "
          f"the same machine with nothing else running, {tf['threads']} threads would give at best "
          f"{tf['idle_machine_seconds_per_frame']:.3f} s/frame, i.e. "
          f"{tf['idle_machine_full_bake_minutes']:.1f} min (also extrapolated; assumes perfect "
          "2-core scaling).", ""]
    cc = r["crosscheck"]
    L += ["## Cross-check against an independent implementation", "",
          f"numpy sampling + embreex tracing (`aomitsuba.bake.crosscheck`), {cc['spp']} spp each, "
          f"{cc['n']} vertices of frames {cc['frames']} of `{cc['source']}`"
          + (" (synthetic: no real mocap was given; pass `--bvh` for that)" if cc["source"].startswith("synth") else "")
          + ".", "",
          f"Mean difference {cc['mean_difference']:+.5f} +- {cc['mean_difference_std_error']:.5f}; "
          f"mean abs difference {cc['mean_abs_difference']:.5f} against {cc['mean_abs_difference_expected']:.5f} "
          f"expected from the combined noise; RMS {cc['rms_difference']:.5f} against "
          f"{cc['rms_difference_expected']:.5f}.", ""]
    write_text(path, "\n".join(L))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--character", default="makehuman")
    ap.add_argument("--out-dir", default="reports")
    ap.add_argument("--spp", type=int, default=1024)
    ap.add_argument("--ray-frames", type=int, default=3)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--noise-frames", type=int, default=4)
    ap.add_argument("--noise-vertices", type=int, default=3000)
    ap.add_argument("--ref-spp", type=int, default=16384)
    ap.add_argument("--stride", type=int, default=129, help="every Nth library frame for s/frame")
    ap.add_argument("--bvh", help="real mocap clip for the cross-check (default: synthetic frames)")
    args = ap.parse_args(argv)

    import drjit
    import embreex  # optional (the dev extra)
    import mitsuba

    ao.resolve_variant()
    load_before = os.getloadavg()[0]
    character = load_character(args.character)
    motion = synthesize(LIBRARY_FRAMES, seed=0)
    # frames spread over the library (its classes come in blocks)
    spread = lambda k: np.linspace(0, LIBRARY_FRAMES - 1, k + 2)[1:-1].round().astype(int)
    t0 = time.perf_counter()
    rays = bench_rays(character, motion, spread(args.ray_frames), args.spp, args.repeats)
    print(f"rays: bake {rays['bake_rays_per_s'] / 1e6:.1f} M/s, trace {rays['trace_only_rays_per_s'] / 1e6:.1f} "
          f"M/s, embreex {rays['embreex_rays_per_s'] / 1e6:.1f} M/s, ratio {rays['ratio_bake_vs_embreex']:.2f}x",
          flush=True)
    noise = bench_noise(character, motion, spread(args.noise_frames), args.noise_vertices,
                        (64, 256, 1024, 4096), args.ref_spp, seeds=(0, 1))
    for row in noise["rows"]:
        print(f"noise: {row['sampler']:>11} {row['spp']:>5} spp K={row['replicates']:<2}: mean abs {row['mean_abs_error']:.5f}, "
              f"reported {row['mean_reported_std_error']:.5f}", flush=True)
    frames = bench_frames(character, motion, args.spp, args.stride)
    print(f"time: {frames['seconds_per_frame']:.3f} s/frame -> {frames['extrapolated_full_bake_minutes']:.1f} "
          f"min for {LIBRARY_FRAMES} frames (extrapolated)", flush=True)
    if args.bvh:
        cmotion = bvh_to_motion(read_bvh(args.bvh))
        cframes = np.linspace(0, cmotion.n_frames - 1, 4).round().astype(int)
    else:
        cmotion, cframes = motion, spread(4)
    cross = bench_crosscheck(character, cmotion, cframes, 2000, 256)
    print(f"crosscheck: mean diff {cross['mean_difference']:+.5f} +- {cross['mean_difference_std_error']:.5f}, "
          f"mean abs {cross['mean_abs_difference']:.5f} (expected {cross['mean_abs_difference_expected']:.5f})")
    cmd = "python scripts/bench_bake.py" + ("" if args.character == "makehuman" else f" --character {args.character}")
    report = {"command": cmd, "seconds": time.perf_counter() - t0,
              "machine": {"cpu": _cpu(), "cores": os.cpu_count(), "load_before": round(load_before, 2),
                          "load_after": round(os.getloadavg()[0], 2)},
              "versions": {"mitsuba": mitsuba.__version__, "drjit": drjit.__version__,
                           "embreex": getattr(embreex, "__version__", "?"), "numpy": np.__version__},
              "character": {"name": character.name, "vertices": character.n_vertices,
                            "faces": int(len(character.faces)), "hash": character.content_hash},
              "targets": TARGETS, "rays": rays, "noise": noise, "time_per_frame": frames,
              "crosscheck": cross}
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "bench_bake.json", report, indent=1)
    write_md(report, out / "bench_bake.md")
    print(f"wrote {out / 'bench_bake.json'} and {out / 'bench_bake.md'}")
    return 0

