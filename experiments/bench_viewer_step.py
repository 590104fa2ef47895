"""What the per-frame step costs in the browser: ms per ``AOModel.update`` on a live cross-fade.

    python scripts/bench_viewer_step.py [--character makehuman] [--n 300] [--batch 1000]
        [--work data/viewer_step] [--out reports/viewer_step]

For each model family on the character (MakeHuman by default: 31 bones): the proxy-sphere model
(every sphere of ``ProxyRig.of``), clustered (5,5) and (10,10) and regional (14 body regions, 5,5),
each fitted on two CMU clips of subject 5 (a walk and a dance, 10 fps) against a stand-in AO
(the step's cost depends on the sizes S, R, K, D, P, m, not on the AO values; models cached in
``--work``). ``aomitsuba view`` writes the folder (one clip per sequence); a page in headless
Chromium poses the skeleton with three.js's ``AnimationMixer`` (the two clips at 50 % each,
advancing 1/60 s a frame) and times, over ``--n`` frames after a warm-up, each frame's
``mixer.update`` (three.js posing the skeleton), ``ao.step.update`` (the step alone: sphere
centres, or features + distances + projections) and ``ao.update`` (the step plus the world-matrix
refresh it starts with), each over ``--batch`` calls (the browser's clock is coarse); medians and
90th percentiles over the frames. Writes OUT.json and OUT.md.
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
from aomitsuba.export.cdp import serve

PAGE = """<!doctype html><link rel="icon" href="data:,"><script type="importmap">
{"imports": {"three": "./three/build/three.module.js", "three/addons/": "./three/examples/jsm/"}}
</script><script type="module">
import * as THREE from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
import { AOModel } from './aomitsuba-ao.js';
const N = %(n)d, BATCH = %(batch)d;
const gltf = await new GLTFLoader().loadAsync('character.glb');
const scene = new THREE.Scene();
scene.add(gltf.scene);
const ao = await AOModel.fromGLTF(gltf);
const mixer = new THREE.AnimationMixer(gltf.scene);
const acts = gltf.animations.slice(0, 2).map((c) => mixer.clipAction(c));
acts.forEach((a) => { a.play(); a.setEffectiveWeight(1 / acts.length); });
const skeleton = ao.mesh.skeleton;
function time(f) { const t0 = performance.now(); for (let i = 0; i < BATCH; i++) f(); return (performance.now() - t0) / BATCH; }
const rows = { mixer: [], step: [], update: [] };
for (let i = 0; i < N + 50; i++) {
  const m = time(() => mixer.update(1 / 60 / BATCH));
  const s = time(() => ao.step.update(skeleton));
  const u = time(() => ao.update());
  if (i >= 50) { rows.mixer.push(m); rows.step.push(s); rows.update.push(u); }
}
const q = (a, p) => { const s = [...a].sort((x, y) => x - y); return s[Math.min(s.length - 1, Math.floor(p * s.length))]; };
window.result = Object.fromEntries(Object.entries(rows).map(([k, v]) => [k, { median_ms: q(v, 0.5), p90_ms: q(v, 0.9) }]));
window.result.bones = skeleton.bones.length;
window.result.clips = acts.map((a) => a.getClip().name);
</script>"""


def _models(ch, m, work: Path) -> dict:
    """name -> fitted model (cached in ``work``), on stand-in AO over the clips' frames."""
    from aomitsuba.model import ClusteredAO, ProxyAO, RegionalAO, body_regions
    from aomitsuba.model.io import load_model, save_model
    from aomitsuba.model.spheres import ProxyRig, skin_inputs
    from aomitsuba.motion.features import pose_features
    work.mkdir(parents=True, exist_ok=True)
    x = pose_features(m)
    rng = np.random.default_rng(0)
    w = rng.normal(size=(x.shape[1], ch.n_vertices)) * 0.3 / np.sqrt(x.shape[1])
    ao = np.clip(0.55 + 0.4 * np.tanh(x @ w), 0, 1).astype(np.float32)    # stand-in, smooth in the pose
    groups = np.asarray(m.sequence)
    makers = {
        "proxy": lambda: ProxyAO(ProxyRig.of(ch), sphere_share=1.0).fit(skin_inputs(ch, m), ao, groups=groups),
        "clustered-5-5": lambda: ClusteredAO(n_clusters=5, n_dims=5).fit(x, ao, groups=groups),
        "clustered-10-10": lambda: ClusteredAO(n_clusters=10, n_dims=10).fit(x, ao, groups=groups),
        "regional-5-5": lambda: RegionalAO(regions=body_regions(ch), n_clusters=5, n_dims=5).fit(x, ao, groups=groups)}
    out = {}
    for name, make in makers.items():
        path = work / f"{name}.npz"
        if path.exists():
            out[name] = load_model(path)
            continue
        t = time.perf_counter()
        model = make()
        model.meta_ = {"character": ch.name, "character_hash": ch.content_hash}
        save_model(model, path)
        print(f"fitted {name} in {time.perf_counter() - t:.0f} s", flush=True)
        out[name] = model
    return out


def _sizes(model) -> str:
    if hasattr(model, "rig"):
        return f"S = {len(model.rig_.sphere_bone)} spheres, J = {model.rig_.n_joints} bones"
    from aomitsuba.model import state as st
    d = st.dims(st.model_state(model))
    return f"R = {d['R']}, K = {d['K']}, D = {d['D']}, P = {d['P']}, m = {min(model.n_blend, d['K'])}"


def run(args) -> int:
    from aomitsuba.character import load_character
    from aomitsuba.export.cdp import Browser
    from aomitsuba.export.viewer import build_viewer
    from aomitsuba.motion.cmu import cmu_library
    from aomitsuba.validate.browser import find_chromium

    chromium = find_chromium()
    if chromium is None:
        raise AomitsubaError("chromium not found")
    ch = load_character(args.character)
    lib = cmu_library(subjects=[5], fps=10)
    labels = np.asarray(lib.labels).astype(str)
    seqs = [next(s for s in np.unique(lib.sequence) if labels[np.flatnonzero(lib.sequence == s)[0]].startswith(c))
            for c in ("walk", "dance")]
    m = lib.subset(np.flatnonzero(np.isin(lib.sequence, seqs)))
    args.work.mkdir(parents=True, exist_ok=True)
    m.save(args.work / "clips.npz")
    models = _models(ch, m, args.work)
    results = []
    load_start = os.getloadavg()[0]
    with Browser(chromium, 320, 240) as b:
        for name, model in models.items():
            out = args.work.resolve() / f"view-{name}"
            build_viewer(model, ch, args.work / "clips.npz", out, "f16", frames=f"0:{m.n_frames}")
            (out / "step.html").write_text(PAGE % {"n": args.n, "batch": args.batch})
            with serve(out) as url:
                b.open(f"{url}/step.html")
                r = b.wait_for("window.result", timeout=600)
            row = {"model": name, "sizes": _sizes(model), **{k: r[k] for k in ("mixer", "step", "update")},
                   "bones": r["bones"], "clips": r["clips"]}
            print(f"{name} ({row['sizes']}): step {r['step']['median_ms'] * 1e3:.1f} us, update "
                  f"{r['update']['median_ms'] * 1e3:.1f} us, mixer {r['mixer']['median_ms'] * 1e3:.1f} us", flush=True)
            results.append(row)
        errors = b.errors()
    if errors:
        raise AomitsubaError(f"console errors: {errors[:3]}")
    doc = {"machine": {"platform": platform.platform(), "processor": platform.processor() or platform.machine(),
                       "chromium": chromium, "cpus": os.cpu_count(), "load_average_1min": [load_start, os.getloadavg()[0]]},
           "character": ch.name, "vertices": ch.n_vertices, "n": args.n, "batch": args.batch,
           "clips": results[0]["clips"] if results else [], "results": results,
           "command": " ".join(["python scripts/bench_viewer_step.py", *sys.argv[1:]]),
           "shader": _shader_cost(Path("reports/viewer.json"))}
    write_text(args.out.with_suffix(".json"), json.dumps(doc, indent=1) + "\n")
    write_text(args.out.with_suffix(".md"), markdown(doc))
    print(f"wrote {args.out.with_suffix('.md')}")
    return 0


def _shader_cost(path: Path) -> dict | None:
    """The AO shader's own cost per frame from ``scripts/bench_viewer.py``'s report, if there."""
    if not path.is_file():
        return None
    r = json.loads(path.read_text())
    ao = [x["ao_ms"] for x in r["results"]]
    return {"report": str(path), "ao_ms_min": min(ao), "ao_ms_max": max(ao), "renderer": r["machine"]["webgl_renderer"]}


def table(doc: dict) -> list[str]:
    """The markdown table of the results (also in reports/viewer.md)."""
    lines = ["| model | sizes | step us | step p90 us | update us | AnimationMixer.update us |",
             "|---|---|---:|---:|---:|---:|"]
    for r in doc["results"]:
        lines.append(f"| {r['model']} | {r['sizes']} | {r['step']['median_ms'] * 1e3:.1f} | "
                     f"{r['step']['p90_ms'] * 1e3:.1f} | {r['update']['median_ms'] * 1e3:.1f} | "
                     f"{r['mixer']['median_ms'] * 1e3:.1f} |")
    return lines


def markdown(doc: dict) -> str:
    m = doc["machine"]
    lines = ["# Web viewer: the per-frame step (AOModel.update) in the browser", "",
             f"{doc['character']} ({doc['vertices']:,} vertices, {doc['results'][0]['bones']} bones), "
             f"two CMU clips ({', '.join(doc['clips'])}) cross-faded at 50 % by three.js's AnimationMixer, "
             f"{doc['n']} frames after a warm-up of 50, each figure the median (or 90th percentile) over the "
             f"frames of one call's time, timed over {doc['batch']} calls. Headless Chromium "
             f"(`{m['chromium']}`, JavaScript on the CPU: {m['processor']}, {m['cpus']} cores shared with other "
             f"jobs, 1-minute load average {m['load_average_1min'][0]:.1f} at the start, "
             f"{m['load_average_1min'][1]:.1f} at the end; {m['platform']}).", ""]
    lines += table(doc)
    lines += ["", "step: `ao.step.update(skeleton)`, what the model needs per frame (proxy: S sphere centres, each "
              "its bone's matrix times the rest centre; clustered / regional: the pose features from the bones' "
              "world rotations, then per region K distances in P dimensions and m D-dimensional projections, the "
              "MLS weights); update: `ao.update()`, the step plus the world-matrix refresh of the object tree it "
              "starts with (what `renderer.render` does anyway); AnimationMixer.update: three.js posing the "
              "same skeleton from the two clips, for scale. Models fitted on a stand-in AO (the cost depends on "
              "the sizes only). Target: <= 200 us per character per frame.", ""]
    sh = doc.get("shader")
    if sh:
        worst = max(r["update"]["median_ms"] for r in doc["results"])
        lines += [f"Next to the shader: the AO's per-vertex work costs {sh['ao_ms_min']:.1f}-{sh['ao_ms_max']:.1f} ms "
                  f"a frame on this machine's software WebGL (`{sh['report']}`, AO on minus AO off, same character), "
                  f"{sh['ao_ms_min'] / worst:.0f}x or more the slowest step here: the step does not limit the "
                  "frame rate.", ""]
    lines += [
              f"Regenerate: `{doc['command']}`.", ""]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    ap.add_argument("--character", default="makehuman")
    ap.add_argument("--n", type=int, default=300, help="frames timed")
    ap.add_argument("--batch", type=int, default=1000, help="calls per timing")
    ap.add_argument("--work", type=Path, default=Path("data") / "viewer_step")
    ap.add_argument("--out", type=Path, default=Path("reports/viewer_step"))
    args = ap.parse_args(argv)
    try:
        return run(args)
    except AomitsubaError as e:
        print(f"bench_viewer_step: error: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
