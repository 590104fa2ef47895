"""``bench.md`` from the report dict that :func:`aomitsuba.bench.run_bench` writes to ``bench.json``:
the headline table (each figure with its same-run peer and the ratio), GT noise against spp,
adaptive against fixed sampling, and the details (machine load, threads, data, sections)."""

from __future__ import annotations


def _m(x: float) -> str:
    return f"{x / 1e6:.1f} M"


def _default_rows(r: dict) -> list[str]:
    """The default model's rows (reports written before it was measured have none)."""
    d = r.get("default_model")
    if not d:
        return []
    return [f"| fit {d['model']}, the default, same data | {d['fit_seconds']:.2f} s "
            f"({d['fit_cpu_seconds']:.2f} CPU s) | ClusteredAO(5, 5): {r['fit_seconds']:.2f} s | "
            f"{d['fit_vs_clustered']:.2f}x |",
            f"| default model evaluation, Dr.Jit (LLVM) | {d['eval_frames_per_s']:,.0f} frames/s | "
            f"ClusteredAO(5, 5): {r['eval_frames_per_s']:,.0f} frames/s | {d['eval_vs_clustered']:.2f}x |",
            f"| default model size, `.aoz` u8 file | {d['aoz_u8_bytes'] / r['character']['vertices']:.1f} B/vertex | "
            f"ClusteredAO(5, 5): {r['aoz_u8_bytes_per_vertex']:.1f} B/vertex | "
            f"{d['aoz_u8_bytes'] / r['aoz_u8_bytes']:.2f}x |"]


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
         *_default_rows(r),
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
