"""What the web viewer's AO shader costs in a browser: ms per frame with AO on vs off, same run.

    python scripts/bench_viewer.py --dataset DS.zarr --proxy-model reports/demo/model.npz \
        [--frames 982:1018] [--n 40] [--size 800x600] [--work data/viewer] [--out reports/viewer]

For each model (the paper's clustered (5,5) and a bigger clustered (10,10), both fitted here on the
dataset's rows outside ``--frames`` and cached in ``--work``, and the proxy-sphere model given) and
encoding (f16, u8): ``aomitsuba view`` of the frames, then the page's bench mode in headless
Chromium: interleaved blocks of frames with the AO shader and with the same material without it,
each frame's render followed by a 1-pixel read so the time includes the GPU's work; medians. On a
machine without a GPU, WebGL runs on SwiftShader (a CPU rasterizer): the ratios, not the ms, are
the comparable figures. Also the screenshot check on the proxy model (the browser's AO-only frame
against the project's raster, aomitsuba.validate.viewer_check, tests/test_viewer.py's measure) and the README's screenshots
(OUT.png: AO off, AO on, AO only, error vs ground truth; OUT_ui.png: the viewer's page).
Writes OUT.json and OUT.md.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

from aomitsuba.atomic import write_text
from aomitsuba.errors import AomitsubaError

READY = "window.aomitsuba && (window.aomitsuba.ready || window.aomitsuba.error)"


def _fit(dataset: Path, rows: np.ndarray, k: int, d: int, work: Path):
    from aomitsuba.model import ClusteredAO
    from aomitsuba.model.data import load_training_data, training_meta
    from aomitsuba.model.io import load_model, save_model
    path = work / f"clustered-{k}-{d}.npz"
    if path.exists():
        return load_model(path)
    x, ao, _, _, seq, meta = load_training_data(dataset)
    train = np.ones(len(x), bool)
    train[rows] = False
    t = time.perf_counter()
    m = ClusteredAO(n_clusters=k, n_dims=d).fit(x[train], ao[train], groups=seq[train])
    m.meta_ = training_meta(dataset, meta, ao.shape[1], int(train.sum()), time.perf_counter() - t,
                            "every row but the viewer's frames")
    work.mkdir(parents=True, exist_ok=True)
    save_model(m, path)
    return m


def _page(browser, url: str):
    browser.open(url)
    browser.wait_for(READY, timeout=600)
    err = browser.evaluate("window.aomitsuba.error")
    if err:
        raise AomitsubaError(f"{url}: {err}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    ap.add_argument("--dataset", required=True, type=Path)
    ap.add_argument("--proxy-model", required=True, type=Path)
    ap.add_argument("--frames", default="982:1018")
    ap.add_argument("--n", type=int, default=40, help="frames timed per mode")
    ap.add_argument("--size", default="800x600")
    ap.add_argument("--work", type=Path, default=Path("data") / "viewer")
    ap.add_argument("--out", type=Path, default=Path("reports/viewer"))
    args = ap.parse_args(argv)
    try:
        return run(args)
    except AomitsubaError as e:
        print(f"bench_viewer: error: {e}", file=sys.stderr)
        return 1


def run(args) -> int:
    from aomitsuba.bake.bake import parse_frames
    from aomitsuba.character import load_recorded_character
    from aomitsuba.export import load_model_file
    from aomitsuba.export.cdp import Browser
    from aomitsuba.export.viewer import build_viewer
    from aomitsuba.validate import viewer_check as vw
    from aomitsuba.validate.browser import find_chromium

    chromium = find_chromium()
    if chromium is None:
        raise AomitsubaError("chromium not found")
    w, h = (int(v) for v in args.size.split("x"))
    proxy = load_model_file(args.proxy_model)
    meta = proxy.meta_
    ch = load_recorded_character(meta["character"], meta.get("character_hash"), args.proxy_model)
    from aomitsuba.bake.dataset import Dataset
    rows = parse_frames(args.frames, Dataset.open(args.dataset).n_frames, str(args.dataset))
    models = {"clustered (5,5)": _fit(args.dataset, rows, 5, 5, args.work),
              "clustered (10,10)": _fit(args.dataset, rows, 10, 10, args.work),
              f"proxy ({proxy.rig_.summary()})": proxy}
    results, check = [], {}
    load_start = os.getloadavg()[0]
    with Browser(chromium, w, h) as b:
        for name, model in models.items():
            for enc in ("f16", "u8"):
                out = args.work.resolve() / f"view-{name.split()[0]}-{np.shape(model.coef_)[0]}-{enc}"
                res = build_viewer(model, ch, args.dataset, out, enc, args.frames)
                _page(b, (out / "index.html").as_uri() + f"?bench={args.n}")
                r = b.evaluate("window.aomitsuba.bench")
                on, off = r["shaded:on"]["median_ms"], r["shaded:off"]["median_ms"]
                pairs = np.array(r["shaded:on"]["block_median_ms"]) / np.array(r["shaded:off"]["block_median_ms"])
                row = {"model": name, "encoding": enc, "on_ms": on, "off_ms": off, "ratio": on / off,
                       "ao_ms": on - off, "gpu_on_ms": r["shaded:on"]["gpu_median_ms"],
                       "gpu_off_ms": r["shaded:off"]["gpu_median_ms"], "block_ratio_p25": float(np.percentile(pairs, 25)),
                       "block_ratio_p75": float(np.percentile(pairs, 75)), "blocks": len(pairs), "on_mean_ms": r["shaded:on"]["mean_ms"],
                       "off_mean_ms": r["shaded:off"]["mean_ms"], "frames_timed": r["shaded:on"]["frames"],
                       "glb_bytes": res["files"]["character.glb"], "kind": res["kind"]}
                print(f"{name} {enc}: AO on {on:.1f} ms, off {off:.1f} ms, x{on / off:.2f} "
                      f"(blocks {np.percentile(pairs, 25):.2f}-{np.percentile(pairs, 75):.2f})", flush=True)
                results.append(row)
                if name.startswith("proxy") and enc == "f16":
                    check = _screens(b, out, args, ch, vw)
        renderer = b.evaluate("window.aomitsuba.renderer")
        vertices = b.evaluate("window.aomitsuba.vertices")
        errors = b.errors()
    if errors:
        raise AomitsubaError(f"console errors: {errors[:3]}")
    doc = {"machine": {"platform": platform.platform(), "processor": platform.processor() or platform.machine(),
                       "webgl_renderer": renderer, "chromium": chromium,
                       "cpus": os.cpu_count(), "load_average_1min": [load_start, os.getloadavg()[0]]},
           "character": ch.name, "vertices": vertices, "frames": args.frames, "size": [w, h], "n": args.n,
           "results": results, "screenshot_check": check,
           "command": "python scripts/bench_viewer.py " + " ".join(sys.argv[1:])}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_text(args.out.with_suffix(".json"), json.dumps(doc, indent=1) + "\n")
    write_text(args.out.with_suffix(".md"), _markdown(doc))
    print(f"wrote {args.out.with_suffix('.md')}")
    return 0


def _screens(b, out: Path, args, ch, vw) -> dict:
    """Screenshot check on MakeHuman (frames 5 and 20) and the README's images."""
    from PIL import Image
    check = {}
    for f in (5, 20):
        c = vw.compare(vw.shot(b, out, f), vw.reference(out, args.dataset, args.frames, f, ch))
        check[f"frame {f}"] = {k: c[k] for k in ("mae", "pixels", "silhouette")}
    panels = []
    for q in ("view=shaded&ao=0", "view=shaded&ao=1", "view=ao", "view=error"):
        b.open((out / "index.html").as_uri() + f"?frame=20&{q}&shot=1")
        b.wait_for(READY, timeout=300)
        wh = b.evaluate("[window.aomitsuba.width, window.aomitsuba.height]")
        import base64
        px = np.frombuffer(base64.b64decode(b.evaluate("window.aomitsuba.pixels")), np.uint8)
        img = px.reshape(wh[1], wh[0], 4)[::-1, :, :3]
        panels.append(img[30:-10, 90:-90])                  # the character, less empty margin
    strip = Image.fromarray(np.concatenate(panels, axis=1))
    strip = strip.resize((strip.width // 2, strip.height // 2), Image.LANCZOS)
    strip.save(args.out.with_suffix(".png"), optimize=True)
    b.open((out / "index.html").as_uri() + "?frame=12&paused=1")
    b.wait_for(READY, timeout=300)
    time.sleep(2)
    shot = args.out.parent / (args.out.name + "_ui.png")
    b.screenshot(shot)
    Image.open(shot).convert("RGB").save(shot, optimize=True)
    return check


def _markdown(doc: dict) -> str:
    m = doc["machine"]
    lines = ["# Web viewer: what the AO shader costs in the browser", "",
             f"{doc['character']} ({doc['vertices']:,} vertices), frames {doc['frames']} of the dataset, "
             f"{doc['size'][0]}x{doc['size'][1]} canvas, {doc['n']} frames per mode in interleaved blocks, "
             "median ms per frame (render + a 1-pixel read, so the GPU's work is inside). "
             f"WebGL: **{m['webgl_renderer']}** — software WebGL on the CPU (no GPU on this machine; "
             f"{m['processor']}, {m['cpus']} cores shared with other jobs: 1-minute load average "
             f"{m['load_average_1min'][0]:.1f} at the start, {m['load_average_1min'][1]:.1f} at the end; "
             f"{m['platform']}), so absolute ms say little about a graphics card; "
             "compare the ratios, AO on against AO off in the same run.", "",
             "| model | coefficients | .glb bytes | AO off ms | AO on ms | AO ms | on / off | per-block ratio, p25-p75 "
             "| GPU timer off / on ms |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|"]
    for r in doc["results"]:
        gpu = "n/a" if r.get("gpu_on_ms") is None else f"{r['gpu_off_ms']:.1f} / {r['gpu_on_ms']:.1f}"
        lines.append(f"| {r['model']} | {r['encoding']} | {r['glb_bytes']:,} | {r['off_ms']:.1f} | {r['on_ms']:.1f} | "
                     f"{r['ao_ms']:.1f} | {r['ratio']:.2f} | {r['block_ratio_p25']:.2f}-{r['block_ratio_p75']:.2f} | {gpu} |")
    lines += ["", f"(on / off: the medians over all {doc['n']} frames per mode; per-block: the ratio of each "
              "AO-on block's median to the AO-off block right before it, which shows how much the shared "
              "machine's load moved the figures.)"]
    lines += ["", "AO off is the same MeshStandardMaterial without the AO code (plain shading); AO on adds, per "
              "vertex, the data-texture fetches and the dot products (clustered: m (D+1) coefficients; proxy: "
              "the analytic occlusion of the spheres its bone lists), and one multiply per fragment.", ""]
    if doc["screenshot_check"]:
        lines += ["Screenshot check on this character (proxy model, f16): the browser's AO-only frame against the "
                  "project's raster (`aomitsuba.validate.raster`, float) of the same frame, camera and AO values, "
                  "sRGB, interior pixels:", "", "| frame | MAE | pixels | silhouette agreement |", "|---|---:|---:|---:|"]
        for f, c in doc["screenshot_check"].items():
            lines.append(f"| {f} | {c['mae']:.5f} | {c['pixels']:,} | {c['silhouette']:.5f} |")
        lines += ["", "(8-bit output alone gives a mean of 1/1020 = 0.00098; the tests' bound is 0.003.)", ""]
    lines += ["How the viewer evaluates the AO (`aomitsuba/export/viewer/ao.js`, `aomitsuba/export/viewer.py`):", "",
              "- Nothing per frame is precomputed: three.js's `AnimationMixer` poses the skeleton (a clip or a "
              "cross-fade of two, any time between keys) and `AOModel.update()` (`aomitsuba-step.js`, the port of "
              "`aomitsuba/export/host_step.py`) computes the shader's inputs from the bones every frame "
              "(clustered: the pose features, the distances to the clusters, the blend weights and clamped "
              "reduced coordinates, R m (D+2) floats as vec4 uniforms; proxy: the posed sphere centres and radii, "
              "4 S floats). Its cost is below (`reports/viewer_step.md`).",
              "- The coefficients always go into a data texture (RGBA32F / RGBA16F / RGBA8, 2048 wide) read by "
              "`gl_VertexID`; the `_AO_COEF*` attributes stay in the file for other consumers but are dropped "
              "from the GPU geometry (WebGL2 guarantees 16 vertex attributes; the (10,10) model has 28 of them).",
              "- u8 costs more than f16 here: each coefficient also fetches its column's scale/offset texel "
              "(SwiftShader's texture fetches are the expensive part on a CPU).",
              "- The proxy model evaluates, per vertex, the analytic occlusion of the spheres its dominant bone "
              "lists (the fitted model cuts each bone's list; the lists follow the group table in the same data "
              "texture) on the GPU-skinned position and normal (three.js's skinning), as `ao_proxy_vertex.glsl` "
              "does: its cost grows with the list length, not S.",
              "- The ms columns are wall time per frame: render + a 1-pixel `readPixels`, so they include three.js's "
              "CPU work (the same in both modes); the GPU-timer column is `EXT_disjoint_timer_query_webgl2` around "
              "the render call (on SwiftShader that \"GPU\" is the same CPU).", ""]
    lines += ["What plays (each checked by `tests/test_viewer.py` against the raster): `ClusteredAO` and its "
              "baselines (e.g. `NearestClusterAO`, m = 1), `RegionalAO` (the vertex's region from `_AO_REGION`) "
              "and `ProxyAO`; coefficients f32, f16 and u8 (u8 with per-column parameters, the only scheme the "
              "`.glb` stores). The played rows are one glTF animation per sequence; the page plays them live "
              "(a clip menu, a blend weight of a second clip, three.js's `crossFadeTo`), and "
              "`tests/test_viewer_live.py` checks the AO of a 50 % cross-fade and of times between keyframes "
              "against the Python model on the page's own bone matrices. Limits: the ground-truth and error views "
              "show clip A's nearest baked keyframe (there is no ground truth between keyframes or in a blend); "
              "`data.js` embeds the `.glb` and the ground truth (2 bytes per vertex and frame), so long motions "
              "make large pages.", ""]
    step = Path(__file__).resolve().parents[1] / "reports" / "viewer_step.json"
    if step.is_file():
        from bench_viewer_step import table
        sd = json.loads(step.read_text())
        worst = max(r["update"]["median_ms"] for r in sd["results"])
        lines += ["## The per-frame step", "",
                  f"`reports/viewer_step.md` (`{sd['command']}`): `AOModel.update` on {sd['character']} "
                  f"({sd['results'][0]['bones']} bones) under a 50 % AnimationMixer cross-fade of two CMU clips, "
                  "JavaScript in headless Chromium, median us per call:", ""] + table(sd) + [
                  "", f"The slowest is {worst * 1e3:.0f} us per character per frame (target 200 us), "
                  f"{min(r['ao_ms'] for r in doc['results']) / worst:.0f}x less than the cheapest AO shader "
                  "cost above: the step does not limit the frame rate.", ""]
    lines += [f"Regenerate: `{doc['command']}`.", ""]
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
