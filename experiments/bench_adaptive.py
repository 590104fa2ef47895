"""Fixed-spp against adaptive bakes in one run -> reports/bench_adaptive.{json,md}.

    python scripts/bench_adaptive.py                  # MakeHuman (needs `aomitsuba assets fetch`)
    python scripts/bench_adaptive.py --character procedural --frames 1 --vertices 500 --out-dir /tmp/b

Protocol (fixed before any score was seen; written into the report):

- Frame sets: ``synthetic-dev`` = library frames 413, 1239, 2065, 2891 (only used to choose the
  headline target); ``synthetic-test`` = frames 826, 1652, 2477, 3303 (the GT-noise frames of
  ``bench_bake``); ``cmu-test`` = 4 frames spread over the shipped CMU library (real motion).
- Configurations: fixed 256 / 512 / 1024 / 2048 / 4096 spp; adaptive targets 0.002 ... 0.005
  with min_spp 64, max_spp 8192 (``bake.adaptive``). Sobol' sampler, K = 4, seed 0.
- Errors on 3000 random vertices against a 16384-spp reference with its own seed stream.
- Headline: the target whose rays per frame at equal mean abs error (fixed rays interpolated
  log-log at the adaptive bake's error) save most on synthetic-dev; reported on the two test sets.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from aomitsuba.atomic import write_json, write_text
from aomitsuba.bake.benchmark import LIBRARY_FRAMES, bench_adaptive, cpu_model, equivalent_fixed

FIXED = (256, 512, 1024, 2048, 4096)
TARGETS = (0.002, 0.0025, 0.003, 0.0035, 0.004, 0.005)
DEV, TEST = (413, 1239, 2065, 2891), (826, 1652, 2477, 3303)
GOALS = {"rays_saving_at_equal_mae": 2.5, "library_minutes": 20.0}


def savings(rows: list) -> list[dict]:
    """Per adaptive row: fixed rays (interpolated) at its mean abs / p99 error over its rays."""
    out = []
    for r in rows:
        if r["kind"] != "adaptive":
            continue
        fx_mae = equivalent_fixed(rows, "mean_abs_error", r["mean_abs_error"])
        fx_p99 = equivalent_fixed(rows, "p99_abs_error", r["p99_abs_error"])
        out.append({"target_error": r["target_error"],
                    "mae_saving": None if fx_mae is None else fx_mae / r["rays_per_frame"],
                    "p99_saving": None if fx_p99 is None else fx_p99 / r["rays_per_frame"]})
    return out


def fmt(x, f="{:.2f}"):
    return "n/a" if x is None else f.format(x)


def write_md(r: dict, path: Path) -> None:
    head = r["headline_target"]
    L = [f"# Adaptive sampling against fixed spp ({r['character']['name']})", "",
         f"Command: `{r['command']}`  ",
         f"Machine: {r['machine']['cpu']}, {r['machine']['cores']} cores, Mitsuba {r['variant']}, "
         f"{r['bench']['threads']} Dr.Jit threads (shared machine: the timings are noisy; the "
         "configurations run interleaved, frame by frame, so their ratios are comparable).  ",
         f"Character: {r['character']['name']}, {r['character']['vertices']} vertices. Run took "
         f"{r['seconds'] / 60:.1f} min.", "", "## Protocol (fixed before the scores)", "",
         *[f"- {line}" for line in r["protocol"]], "",
         "## Results", ""]
    for name, s in r["bench"]["sets"].items():
        L += [f"### {name}: {s['source']}, frames {s['frames']}", "",
              "| bake | rays/frame (M) | s/frame | mean spp | mean abs err | p99 abs err | RMS err | "
              "RMS reported SE | SE > target |", "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
        for row in s["rows"]:
            label = f"fixed {row['spp']}" if row["kind"] == "fixed" else f"adaptive E={row['target_error']}"
            L.append(f"| {label} | {row['rays_per_frame'] / 1e6:.1f} | {row['seconds_per_frame']:.2f} | "
                     f"{row['mean_spp']:.0f} | {row['mean_abs_error']:.5f} | {row['p99_abs_error']:.5f} | "
                     f"{row['rms_error']:.5f} | {row['rms_reported_std_error']:.5f} | "
                     f"{fmt(row.get('share_std_error_above_target'), '{:.1%}')} |")
        L += ["", "Savings (fixed rays needed for the adaptive bake's error, interpolated log-log, over the "
              "adaptive bake's rays; > 1: adaptive is cheaper):", "",
              "| target | at equal mean abs error | at equal p99 abs error |", "|---:|---:|---:|"]
        L += [f"| {x['target_error']} | {fmt(x['mae_saving'])}x | {fmt(x['p99_saving'])}x |"
              for x in r["savings"][name]]
        b = s["optimal_allocation_bound"]
        L += ["", f"Bound: splitting the fixed {r['bench']['bound_spp']}-spp bake's rays between vertices optimally "
              f"(knowing each vertex's standard error) lowers the mean standard error from {b['mean_std_error_fixed']:.5f} "
              f"to {b['mean_std_error_optimal']:.5f}: equal error with {b['rays_for_equal_error']:.2f}x the "
              f"rays, a saving of at most {1 / b['rays_for_equal_error']:.2f}x before the pilot's cost.", ""]
        fx = next((x for x in s["rows"] if x["kind"] == "fixed" and x["spp"] == r["bench"]["bound_spp"]), None)
        if fx is not None:
            L += [f"Fixed {fx['spp']} spp by band of the reference AO (RMS error): " + ", ".join(
                f"{b['band']} {b['rms_error']:.5f} ({b['vertices']} vertices)" for b in fx["bands"] if b["vertices"])
                + ".", ""]
        ad = next(x for x in s["rows"] if x["kind"] == "adaptive" and x["target_error"] == head)
        L += [f"Bias (adaptive E={head}, estimate minus reference, by the reference's AO):", "",
              "| band | vertices | mean signed error | its std error | within 2 SE | RMS error | RMS reported SE |",
              "|---|---:|---:|---:|---|---:|---:|"]
        for bnd in ad["bands"]:
            if not bnd["vertices"]:
                continue
            ok = abs(bnd["mean_signed_error"]) <= 2 * bnd["standard_error_of_mean"]
            L.append(f"| {bnd['band']} | {bnd['vertices']} | {bnd['mean_signed_error']:+.6f} | "
                     f"{bnd['standard_error_of_mean']:.6f} | {'yes' if ok else 'NO'} | {bnd['rms_error']:.5f} | "
                     f"{bnd['rms_reported_std_error']:.5f} |")
        L.append("")
    ex = r["extrapolation"]
    L += ["## Whole libraries (extrapolated from s/frame above, not run)", "",
          "| library | frames | fixed 1024 spp | adaptive E=" + str(head) + " |", "|---|---:|---:|---:|"]
    for lib in ex:
        L.append(f"| {lib['library']} | {lib['frames']} | {lib['fixed_1024_minutes']:.1f} min | "
                 f"{lib['adaptive_minutes']:.1f} min |")
    L += ["", "## Verdict", "", *r["verdict"], ""]
    write_text(path, "\n".join(L))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--character", default="makehuman")
    ap.add_argument("--out-dir", default="reports")
    ap.add_argument("--frames", type=int, default=4, help="frames per set (the first N of each)")
    ap.add_argument("--vertices", type=int, default=3000)
    ap.add_argument("--ref-spp", type=int, default=16384)
    args = ap.parse_args(argv)

    import mitsuba as mi

    from aomitsuba.bake import ao
    from aomitsuba.character import load_character
    from aomitsuba.motion.cmu import cmu_library
    from aomitsuba.motion.synth import synthesize
    ao.resolve_variant()
    character = load_character(args.character)
    synth = synthesize(LIBRARY_FRAMES, seed=0)
    cmu = cmu_library()
    k = args.frames
    cmu_frames = np.linspace(0, cmu.n_frames - 1, 6)[1:-1].round().astype(int)
    sets = {"synthetic-dev": (synth, list(DEV[:k])), "synthetic-test": (synth, list(TEST[:k])),
            "cmu-test": (cmu, [int(x) for x in cmu_frames[:k]])}
    t0 = time.perf_counter()
    bench = bench_adaptive(character, sets, args.vertices, FIXED, TARGETS, args.ref_spp)
    sav = {name: savings(s["rows"]) for name, s in bench["sets"].items()}
    dev = sav["synthetic-dev"]
    best = max(dev, key=lambda x: (-1.0 if x["mae_saving"] is None else x["mae_saving"], x["target_error"]))
    head = best["target_error"]
    extra = []
    for lib, name, frames in (("synthetic (4130 frames)", "synthetic-test", LIBRARY_FRAMES),
                              ("shipped CMU (30 fps)", "cmu-test", cmu.n_frames)):
        rows = bench["sets"][name]["rows"]
        f = next(x for x in rows if x["kind"] == "fixed" and x["spp"] == 1024)
        a = next(x for x in rows if x["kind"] == "adaptive" and x["target_error"] == head)
        extra.append({"library": lib, "frames": int(frames), "fixed_1024_minutes": f["seconds_per_frame"] * frames / 60,
                      "adaptive_minutes": a["seconds_per_frame"] * frames / 60})
    verdict = []
    for name in ("synthetic-test", "cmu-test"):
        x = next(v for v in sav[name] if v["target_error"] == head)
        b = bench["sets"][name]["optimal_allocation_bound"]["rays_for_equal_error"]
        inv = lambda v: None if v is None else 1 / v  # noqa: E731
        verdict.append(f"- {name}: adaptive E={head} takes {fmt(inv(x['mae_saving']))}x the rays of a fixed bake of "
                       f"equal mean abs error (target: {GOALS['rays_saving_at_equal_mae']}x fewer) and "
                       f"{fmt(inv(x['p99_saving']))}x the rays of one with equal p99 error; no per-vertex "
                       f"allocation can do better than {b:.2f}x at equal mean error on these frames.")
    cmd = "python scripts/bench_adaptive.py" + ("" if args.character == "makehuman" else f" --character {args.character}")
    protocol = [
        f"Frame sets: synthetic-dev {sets['synthetic-dev'][1]} (chooses the headline target only), synthetic-test "
        f"{sets['synthetic-test'][1]} (bench_bake's GT-noise frames), cmu-test {sets['cmu-test'][1]} of the shipped "
        "CMU library (real motion).",
        f"Fixed {', '.join(map(str, FIXED))} spp; adaptive targets {', '.join(map(str, TARGETS))} (min_spp "
        f"{bench['min_spp']}, max_spp {bench['max_spp']}). Sobol' sampler, K = 4 replicates, seed 0.",
        f"Errors on {bench['vertices_compared']} random vertices against a {bench['reference_spp']}-spp reference "
        "(seed 1000, its own stream); rays per frame count every vertex, the adaptive pilot included.",
        "Headline target: the largest saving at equal mean abs error on synthetic-dev (fixed rays interpolated "
        f"log-log at the adaptive error) -- E = {head}; reported on the test sets.",
        "Unbiasedness: mean signed error per band of the reference AO within 2 of its standard errors of zero."]
    report = {"command": cmd, "seconds": time.perf_counter() - t0, "variant": mi.variant(),
              "machine": {"cpu": cpu_model(), "cores": os.cpu_count()},
              "character": {"name": character.name, "vertices": character.n_vertices},
              "protocol": protocol, "goals": GOALS, "bench": bench, "savings": sav, "headline_target": head,
              "extrapolation": extra, "verdict": verdict}
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "bench_adaptive.json", report, indent=1)
    write_md(report, out / "bench_adaptive.md")
    print("\n".join(verdict))
    print(f"wrote {out / 'bench_adaptive.json'} and {out / 'bench_adaptive.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
