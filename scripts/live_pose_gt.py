#!/usr/bin/env python
"""The AO of poses three.js makes (cross-fades, times between keyframes) against ground truth baked on them.

    python scripts/live_pose_gt.py [--frames 300] [--spp 64] [--poses 24] [--work data/live_pose_gt]
        [--out reports/live_pose_gt]

The procedural character over the synthetic library (``--frames`` frames, seed 0), baked at
``--spp``; the default proxy-sphere model and the paper's clustered (5,5) fitted on every baked
frame. In headless Chromium, three.js's ``AnimationMixer`` plays the viewer's clips of the first
two sequences: ``--poses`` cross-fades of the two at 50 % (both clips between keyframes) and as
many poses of the first clip halfway between its keyframes; the page's bone matrices come back.
Each pose is turned into the rig's local rotations (inverse forward kinematics; checked on
keyframes against the pipeline's own posing), skinned with the bake's own skinning and baked with
the dataset's settings (its own sample keys); the model's AO is the Python model on the page's
bones (:mod:`aomitsuba.export.host_step`; ``tests/test_viewer_live.py`` shows the page's AO is the
same to 2e-5). Compared with the models' error on the two clips' own (training) keyframes, and with
the ground truth's noise (mean standard error of the bake). Writes OUT.json and OUT.md.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
from pathlib import Path

import numpy as np

from aomitsuba.atomic import write_text
from aomitsuba.errors import AomitsubaError

PAGE = """<!doctype html><link rel="icon" href="data:,"><script type="importmap">
{"imports": {"three": "./three/build/three.module.js", "three/addons/": "./three/examples/jsm/"}}
</script><script type="module">
import * as THREE from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
const gltf = await new GLTFLoader().loadAsync('character.glb');
const scene = new THREE.Scene();
scene.add(gltf.scene);
let mesh = null;
gltf.scene.traverse((o) => { if (o.isSkinnedMesh && !mesh) mesh = o; });
const mixer = new THREE.AnimationMixer(gltf.scene);
const actions = gltf.animations.map((c) => mixer.clipAction(c));
window.live = {
  durations: gltf.animations.map((c) => c.duration),
  pose({ a, ta, b = null, tb = 0, fade = 0 }) {
    mixer.stopAllAction();
    actions[a].reset().play();
    if (b !== null) { actions[b].reset().play(); actions[a].crossFadeTo(actions[b], fade, false); actions[b].time = tb; }
    actions[a].time = ta;
    mixer.update(fade / 2);
    scene.updateMatrixWorld();
    return { bones: mesh.skeleton.bones.map((x) => Array.from(x.matrixWorld.elements)),
             weights: actions.map((x) => x.getEffectiveWeight()) };
  },
};
</script>"""


def local_pose(character, bones_y: np.ndarray):
    """(rig-local rotations [F,J,3,3], root translation [F,3]) of bone world matrices [F,J,4,4]
    (glTF frame): :func:`~aomitsuba.character.kinematics.forward_kinematics` inverted."""
    sk = character.skeleton
    c4 = np.eye(4)
    c4[:3, :3] = [[1, 0, 0], [0, 0, -1], [0, 1, 0]]                       # Y up -> Z up
    g = c4 @ bones_y
    rest = sk.rest_matrices
    rot = np.empty(g.shape[:2] + (3, 3))
    root = np.zeros((len(g), 3))
    for j, p in enumerate(sk.parents):
        if p < 0:
            rot[:, j] = rest[j][:3, :3].T @ g[:, j, :3, :3]
            root += g[:, j, :3, 3] - rest[j][:3, 3]
        else:
            rel = np.linalg.inv(rest[p]) @ rest[j]
            rot[:, j] = (np.linalg.inv(rel) @ np.linalg.inv(g[:, p]) @ g[:, j])[:, :3, :3]
    return rot, root


def run(args) -> int:
    from aomitsuba.bake import ao as ao_mod
    from aomitsuba.bake.bake import bake, make_scene
    from aomitsuba.bake.dataset import Dataset
    from aomitsuba.character import load_character
    from aomitsuba.character.skinning import skin_local
    from aomitsuba.export import animation as an
    from aomitsuba.export import host
    from aomitsuba.export import host_step as hs
    from aomitsuba.export.cdp import Browser, serve
    from aomitsuba.export.viewer import build_viewer
    from aomitsuba.model import ClusteredAO, ProxyAO
    from aomitsuba.model.data import load_training_data
    from aomitsuba.model.spheres import ProxyRig, skin_inputs
    from aomitsuba.motion import retarget
    from aomitsuba.motion.synth import synthesize
    from aomitsuba.validate.browser import find_chromium

    chromium = find_chromium()
    if chromium is None:
        raise AomitsubaError("chromium not found")
    ch = load_character("procedural")
    m = synthesize(frames=args.frames, seed=0)
    args.work.mkdir(parents=True, exist_ok=True)
    ds_path = args.work / f"train-{args.frames}-{args.spp}spp.zarr"
    bake(ch, [m], ds_path, spp=args.spp)
    x, ao, _, _, seq, _ = load_training_data(ds_path)
    ds = Dataset.open(ds_path)
    std = np.asarray(ds.std_error, np.float32)
    xs = skin_inputs(ch, ds.motions())
    models = {"proxy (default)": ProxyAO(ProxyRig.of(ch)).fit(xs, ao, groups=seq),
              "clustered (5,5)": ClusteredAO(n_clusters=5, n_dims=5).fit(x, ao, groups=seq)}
    inputs = {"proxy (default)": xs, "clustered (5,5)": x}
    labels = np.asarray(ds.labels).astype(str)
    two = np.flatnonzero(np.isin(seq, np.unique(seq)[:2]))               # the first two sequences
    rows = {"A": np.flatnonzero(seq == np.unique(seq)[0]), "B": np.flatnonzero(seq == np.unique(seq)[1])}
    fps = m.fps
    out = args.work.resolve() / "view"
    build_viewer(models["clustered (5,5)"], ch, ds_path, out, "f32", frames=f"{two[0]}:{two[-1] + 1}")
    (out / "live.html").write_text(PAGE)
    specs = {"cross-fade 50 %": [], "between keyframes": [], "keyframes (check)": []}
    n_a, n_b = len(rows["A"]), len(rows["B"])
    for i in range(args.poses):
        ta = (1.5 + (i * (n_a - 3)) // args.poses) / fps          # halfway between keyframes, >= 1.5
        tb = (1.5 + (i * 7 + 3) % (n_b - 3)) / fps
        fade = 2.0 / fps
        specs["cross-fade 50 %"].append({"a": 0, "ta": ta - 1.0 / fps, "b": 1, "tb": tb - 1.0 / fps, "fade": fade})
        specs["between keyframes"].append({"a": 0, "ta": ta})
    specs["keyframes (check)"] = [{"a": 0, "ta": k / fps} for k in (0, n_a // 2, n_a - 1)]
    bones = {}
    with serve(out) as url, Browser(chromium, 320, 240) as b:
        b.open(f"{url}/live.html")
        b.wait_for("window.live", timeout=120)
        for name, ss in specs.items():
            got = [b.evaluate(f"window.live.pose({json.dumps(s)})") for s in ss]
            if name.startswith("cross"):
                w = np.array([g["weights"][:2] for g in got])
                if np.abs(w - 0.5).max() > 1e-6:
                    raise AomitsubaError(f"cross-fade weights {w.tolist()} are not 50 %")
            bones[name] = np.stack([np.asarray(g["bones"]).reshape(-1, 4, 4).transpose(0, 2, 1) for g in got])
        if b.errors():
            raise AomitsubaError(f"console errors: {b.errors()[:3]}")
    # the inverse kinematics reproduce the pipeline's posing on keyframes
    rot, root = local_pose(ch, bones["keyframes (check)"])
    v, _ = skin_local(ch, rot, root, "numpy")
    keys = rows["A"][[0, n_a // 2, n_a - 1]]
    want, _ = retarget.skin(ch, ds.motions()[0], keys, backend="numpy")
    ik_error = float(np.abs(v - want).max())
    if ik_error > 1e-4:
        raise AomitsubaError(f"inverse kinematics off by {ik_error} m on keyframes")
    a = ds.attrs
    scene = make_scene(ch, a)
    results, noise = [], {"baked training frames": float(std.mean())}
    gts = {}
    for name in ("cross-fade 50 %", "between keyframes"):
        rot, root = local_pose(ch, bones[name])
        verts, normals = skin_local(ch, rot, root, "drjit")
        gt, se = [], []
        for i in range(len(verts)):
            g, s = ao_mod.vertex_ao(verts[i], normals[i], ch.faces, a["spp"], seed=a["seed"],
                                    frame_key=10_000_000 + 1000 * len(gts) + i, sampler=a["sampler"],
                                    replicates=a["replicates"], epsilon=a["epsilon"], scene=scene)
            gt.append(g)
            se.append(s)
        gts[name] = np.stack(gt)
        noise[name] = float(np.mean(se))
    own = np.concatenate([rows["A"], rows["B"]])
    r_own, t_own, _ = retarget.pose(ch, ds.motions()[0].subset(own))
    own_bones = host.bone_matrices(ch, an.character_animation(ch, r_own, t_own, fps))
    for mname, model in models.items():
        lay = host.layout(model, ch, ds.motions()[0])
        key = "skin_inputs" if lay["kind"] == "proxy" else "features"
        e_own = float(np.abs(model.predict(inputs[mname][own]) - ao[own]).mean())
        results.append({"model": mname, "set": "the two clips' own keyframes (training)", "frames": int(len(own)),
                        "mae": e_own, "gt_noise": float(std[own].mean())})
        xk = np.stack([hs.step(lay, bb)[key] for bb in own_bones])       # the same frames as the live step reads them
        e_key = float(np.abs(model.predict(xk) - ao[own]).mean())
        results.append({"model": mname, "set": "the same keyframes, inputs read off the bones", "frames": int(len(own)),
                        "mae": e_key, "gt_noise": float(std[own].mean()), "minus_own": e_key - e_own})
        for name in ("cross-fade 50 %", "between keyframes"):
            xin = np.stack([hs.step(lay, bb)[key] for bb in bones[name]])
            e = float(np.abs(model.predict(xin) - gts[name]).mean())
            results.append({"model": mname, "set": name, "frames": int(len(xin)), "mae": e,
                            "gt_noise": noise[name], "minus_own": e - e_own})
        print(mname, [(r["set"], round(r["mae"], 5)) for r in results if r["model"] == mname], flush=True)
    doc = {"character": ch.name, "vertices": ch.n_vertices, "frames": args.frames, "spp": args.spp,
           "poses": args.poses, "clips": [str(labels[rows["A"][0]]), str(labels[rows["B"][0]])],
           "ik_error_m": ik_error, "results": results,
           "machine": {"platform": platform.platform(), "cpus": os.cpu_count()},
           "command": " ".join(["python scripts/live_pose_gt.py", *sys.argv[1:]])}
    write_text(args.out.with_suffix(".json"), json.dumps(doc, indent=1) + "\n")
    write_text(args.out.with_suffix(".md"), markdown(doc))
    print(f"wrote {args.out.with_suffix('.md')}")
    return 0


def markdown(doc: dict) -> str:
    lines = ["# The AO of live poses (three.js cross-fades, times between keyframes) against ground truth", "",
             f"{doc['character']} ({doc['vertices']:,} vertices), synthetic library of {doc['frames']} frames baked "
             f"at {doc['spp']} spp, models fitted on every baked frame; three.js's AnimationMixer poses clips "
             f"{doc['clips'][0]} (A) and {doc['clips'][1]} (B) of the viewer: {doc['poses']} cross-fades A -> B at "
             f"50 % (both between keyframes) and {doc['poses']} times halfway between A's keyframes; each pose "
             "baked with the dataset's settings from the page's bone matrices (inverse kinematics, "
             f"{doc['ik_error_m']:.1e} m off the pipeline's own posing on keyframes). Mean |model - GT| per "
             "vertex and frame; GT noise: the bake's mean standard error on those frames.", "",
             "| model | poses | frames | MAE | minus the own keyframes' | GT noise |", "|---|---|---:|---:|---:|---:|"]
    for r in doc["results"]:
        d = f"{r['minus_own']:+.4f}" if "minus_own" in r else ""
        lines.append(f"| {r['model']} | {r['set']} | {r['frames']} | {r['mae']:.4f} | {d} | {r['gt_noise']:.4f} |")
    lines += ["", "The own keyframes are training frames (the fit saw them), first with the dataset's inputs, then "
              "with the inputs the live step reads off the same poses' bones (for the clustered model on this rig "
              "the finger joints, which it has no bones for, are held at the training mean there: the difference "
              "is what that costs); the live poses are new poses between them, so an increase beyond the GT "
              "noise is the model's interpolation error, not the step's (the step reproduces the model's inputs "
              "exactly: `tests/test_export_host.py`, `tests/test_viewer_live.py`).",
              "", f"Regenerate: `{doc['command']}`.", ""]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--spp", type=int, default=64)
    ap.add_argument("--poses", type=int, default=24)
    ap.add_argument("--work", type=Path, default=Path("data") / "live_pose_gt")
    ap.add_argument("--out", type=Path, default=Path("reports/live_pose_gt"))
    args = ap.parse_args(argv)
    try:
        return run(args)
    except AomitsubaError as e:
        print(f"live_pose_gt: error: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
