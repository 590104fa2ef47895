#!/usr/bin/env python
"""Your own character, first class: the evidence that a user's rig is as good a citizen as MakeHuman.

    python scripts/own_character.py [--work data/own] [--out reports/own_character] \
        [--demo data/own/demo] [--robot reports/robot.json] [--spp 256] [--ao-frames 6]

Protocol (written before any figure below was seen; the split of each part is fixed here):

1. **Namings.** MakeHuman (its CMU-named rig) written as a glb under every built-in naming
   (``scripts/rig_variants.py``: Mixamo in centimetres under a 0.01 armature, unprefixed
   Mixamo, Unreal, VRM, Character Creator, Blender-style; end bones and helpers added), its rest
   pose MakeHuman's T-pose, then loaded as a user's file is, with no map. Per naming: what
   recognition found, and the posed skin against the native path's on 24 frames of CMU subject 3
   (the shipped library), with the joints the naming does not play one to one held still
   (``DIFFERS``; bound: 1e-5 m) and as the library plays them (what those joints are worth).
2. **A-pose.** MakeHuman's own bind pose (upper arms ~48 degrees down, legs apart) written as a
   Mixamo glb: recognition must call it an A-pose and bring it to a T-pose at load; the posed skin
   against the native path (which uses MakeHuman's own T-pose file) on the same frames, and the AO
   baked at ``--spp`` on ``--ao-frames`` of them (same seeds), against the native path's and
   against the T-pose variant's.
3. **An unseen humanoid on real motion.** The demo's job on the Mixamo-named MakeHuman
   (``aomitsuba demo --character data/own/makehuman-mixamo.glb --out data/own/demo --data
   data/own/demo-data``): trained on
   CMU subjects 1, 5, 6, 7 at 3 fps, tested on subject 3 at 10 fps. On its dataset (``--demo``): the
   default model (what the demo chose) against static AO, global linear and the paper's clustered
   (5, 5) fitted on the same training frames, mean abs error on subject 3 against its 128-spp bake;
   and the demo's own validation against its 4096-spp reference. Targets (issue 31): default <=
   0.35x static, >= 1.8x better than global linear.
4. **The robot held out by animation** (``reports/robot.json``, ``scripts/robot_report.py``):
   target default <= 0.6x static.

Writes OUT.json and OUT.md.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import json
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _rig_variants():
    spec = importlib.util.spec_from_file_location("rig_variants", ROOT / "scripts" / "rig_variants.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _still(motion, joints):
    rot = np.array(motion.rotations)
    for j in joints:
        if j in motion.joints:
            rot[:, motion.joints.index(j)] = np.eye(3)
    return dataclasses.replace(motion, rotations=rot)


def _load(path):
    from aomitsuba.character import load_character
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_character(str(path))


def namings(work: Path, native, motion, rv) -> dict:
    from aomitsuba.motion.retarget import skin
    base = skin(native, motion, backend="numpy")[0]
    out = {}
    for naming in rv.RENAMES:
        path = work / f"makehuman-{naming}.glb"
        path.write_bytes(rv.variant_glb(native, naming))
        ch = _load(path)
        h = ch.humanoid
        held = _still(motion, rv.DIFFERS[naming])
        d_held = np.linalg.norm(skin(ch, held, backend="numpy")[0] - skin(native, held, backend="numpy")[0], axis=-1)
        d_full = np.linalg.norm(skin(ch, motion, backend="numpy")[0] - base, axis=-1)
        why = {}
        for w in h.ignored.values():
            why[w] = why.get(w, 0) + 1
        out[naming] = {"file_bytes": path.stat().st_size, "bones": len(ch.skeleton), "vertices": ch.n_vertices,
                       "naming_found": h.naming, "rest": h.rest, "mapped": len(h.joint_map), "ignored": why,
                       "problems": list(h.problems), "missing": list(h.missing),
                       "held_still": list(rv.DIFFERS[naming]), "max_m_held": float(d_held.max()),
                       "max_m_full": float(d_full.max()), "median_m_full": float(np.median(d_full))}
        print(f"{naming}: {h.naming}, {len(h.joint_map)} mapped, held {d_held.max():.2e} m, full {d_full.max():.4f} m")
    return out


def a_pose(work: Path, native, motion, rv, spp: int, n_ao: int) -> dict:
    from aomitsuba.bake.ao import vertex_ao
    from aomitsuba.motion.retarget import skin
    path = work / "makehuman-mixamo-apose.glb"
    path.write_bytes(rv.variant_glb(native, "mixamo", a_pose=True))
    ch = _load(path)
    tpose = _load(work / "makehuman-mixamo.glb")
    v0, n0 = skin(native, motion, backend="numpy")
    v1, n1 = skin(ch, motion, backend="numpy")
    d = np.linalg.norm(v1 - v0, axis=-1)
    frames = np.linspace(0, motion.n_frames - 1, n_ao).round().astype(int)
    v2, n2 = skin(tpose, motion.subset(frames), backend="numpy")
    ao = {k: [] for k in ("native", "a_pose", "t_pose")}
    se = []
    for i, f in enumerate(frames):
        for key, (v, n) in (("native", (v0[f], n0[f])), ("a_pose", (v1[f], n1[f])), ("t_pose", (v2[i], n2[i]))):
            a, s = vertex_ao(v, n, native.faces, spp, seed=0, frame_key=int(f))
            ao[key].append(a)
            if key == "native":
                se.append(s)
    ao = {k: np.stack(v) for k, v in ao.items()}
    h = ch.humanoid
    return {"rest": h.rest, "arm_angle_deg": h.arm_angle, "naming_found": h.naming,
            "vertex_max_m": float(d.max()), "vertex_median_m": float(np.median(d)),
            "vertex_p99_m": float(np.percentile(d, 99)), "share_over_1mm": float((d > 1e-3).mean()),
            "ao_frames": frames.tolist(), "spp": spp,
            "ao_mae_apose_vs_native": float(np.abs(ao["a_pose"] - ao["native"]).mean()),
            "ao_mae_tpose_vs_native": float(np.abs(ao["t_pose"] - ao["native"]).mean()),
            "gt_noise_mae": float(np.sqrt(2 / np.pi) * np.mean(se))}


def unseen(demo: Path, demo_data: Path) -> dict | None:
    """Part 3 on the demo's dataset (None when the demo has not been run)."""
    from aomitsuba.bake.dataset import Dataset
    from aomitsuba.export import load_model_file
    from aomitsuba.model import ClusteredAO, GlobalLinearAO, StaticAO
    from aomitsuba.model.io import model_bytes
    from aomitsuba.model.spheres import skin_inputs
    from aomitsuba.validate.stability import label_holdout
    metrics_path = demo / "metrics.json"
    sets = sorted(demo_data.glob("*.zarr"))
    if not metrics_path.is_file() or not sets:
        return None
    metrics = json.loads(metrics_path.read_text())
    ds = Dataset.open(sets[0])
    labels, seq = ds.labels, ds.sequence
    test = label_holdout(labels, ("*:s3",))
    train = ~test
    x, ao = ds.features, ds.ao
    default = load_model_file(demo / "model.npz")
    from aomitsuba.character import load_character
    ch = load_character(ds.attrs["character"])
    skin = skin_inputs(ch, ds.motions())
    rows = {}
    for name, m, inputs in (("default (" + type(default).__name__ + ")", default, skin),
                            ("static", StaticAO().fit(x[train], ao[train]), x),
                            ("global linear", GlobalLinearAO().fit(x[train], ao[train], groups=seq[train]), x),
                            ("clustered K=5 D=5", ClusteredAO(5, 5).fit(x[train], ao[train], groups=seq[train]), x)):
        rows[name] = {"test_mae": float(np.abs(m.predict(inputs[test]) - ao[test]).mean()),
                      "model_bytes": int(model_bytes(m))}
    st = rows["static"]["test_mae"]
    dflt = next(iter(rows.values()))["test_mae"]
    return {"dataset": str(sets[0]), "train_frames": int(train.sum()), "test_frames": int(test.sum()),
            "spp": ds.attrs.get("spp"), "models": rows, "default_vs_static": dflt / st,
            "global_linear_vs_default": rows["global linear"]["test_mae"] / dflt,
            "validation": {"passed": metrics.get("passed"),
                           "thresholds": {n: {"value": t.get("value"), "limit": t.get("limit"), "passed": t.get("passed")}
                                          for n, t in metrics.get("thresholds", {}).items()}}}


def markdown(f: dict, command: str) -> str:
    rows = "\n".join(
        f"| {n} | {r['naming_found']} | {r['rest']} | {r['bones']} | {r['mapped']} | "
        f"{', '.join(f'{k} {v}' for k, v in r['ignored'].items()) or '-'} | {r['max_m_held']:.1e} | "
        f"{r['max_m_full'] * 1000:.1f} / {r['median_m_full'] * 1000:.2f} |" for n, r in f["namings"].items())
    a = f["a_pose"]
    out = [f"""# Your own character: any humanoid rig, no map

Protocol and commands: `scripts/own_character.py` (written before the figures). Machine: this
project's 2-core machine, shared; the figures are geometric and AO errors, not timings.

## 1. Every built-in naming loads as the same humanoid

MakeHuman (13,380 vertices, 31 bones) written as a glb under each naming (`scripts/rig_variants.py`:
renamed bones, end bones and helpers added; Mixamo in centimetres under a 0.01 armature scale), its
rest pose MakeHuman's T-pose, loaded with no map. Posed by 24 frames of CMU subject 3 against the
native path: "held" holds still the joints the naming does not play one to one (Mixamo, CC, VRM and
the Blender-style rig have no finger-base bone, several no hip joints; bound 1e-5 m), "as played"
leaves them to the library (their own small turns are then lost: what those joints are worth).

| naming | found | rest | bones | mapped | ignored | max diff held (m) | as played: max / median (mm) |
|---|---|---|---|---|---|---|---|
{rows}

## 2. An A-pose rig is brought to the T-pose at load

MakeHuman's own bind pose (its upper arms {a['arm_angle_deg']:.0f} degrees below the horizontal, legs apart)
as a Mixamo glb: recognised as **{a['rest']}** ({a['naming_found']} naming), turned to a T-pose at load
(upper arms and thighs onto the lateral and vertical axes, forearms and shins straightened). Against
the native path, which uses MakeHuman's hand-made T-pose file: posed vertices median
{a['vertex_median_m'] * 1000:.2f} mm, 99th percentile {a['vertex_p99_m'] * 1000:.1f} mm, max
{a['vertex_max_m'] * 1000:.1f} mm ({100 * a['share_over_1mm']:.1f} % of vertex-frames over 1 mm: the two
T-poses differ by a few degrees at the shoulders and wrists, and an A-pose mesh skinned back to a
T-pose is not the T-pose mesh). AO on {len(a['ao_frames'])} frames at {a['spp']} spp, same seeds: the
A-pose variant differs from the native path by {a['ao_mae_apose_vs_native']:.4f} mean abs (the GT noise
at this spp is {a['gt_noise_mae']:.4f}), the T-pose variant by {a['ao_mae_tpose_vs_native']:.4f} (the
same vertices: the same AO).
"""]
    u = f.get("unseen")
    if u:
        mrows = "\n".join(f"| {n} | {r['test_mae']:.4f} | {r['test_mae'] / u['models']['static']['test_mae']:.2f} | "
                          f"{r['model_bytes']:,} |" for n, r in u["models"].items())
        th = "\n".join(f"| {n} | {'-' if t['value'] is None else format(t['value'], '.4g')} | {t['limit']} | "
                       f"{'skipped' if t['passed'] is None else ('pass' if t['passed'] else 'FAIL')} |"
                       for n, t in u["validation"]["thresholds"].items())
        out.append(f"""
## 3. An unseen humanoid on real motion (the demo on the Mixamo-named file)

`aomitsuba demo --character data/own/makehuman-mixamo.glb` retargets the shipped CMU library onto
the file with no map: {u['train_frames']} training frames (subjects 1, 5, 6, 7 at 3 fps), tested on
subject 3 ({u['test_frames']} frames at 10 fps), baked at {u['spp']} spp. Mean abs error on subject 3
against that bake, every model fitted on the same training frames:

| model | subject 3 error | vs static | bytes |
|---|---|---|---|
{mrows}

The default model errs **{u['default_vs_static']:.2f}x static** (target <= 0.35) and global linear errs
**{u['global_linear_vs_default']:.2f}x** the default's (target >= 1.8). The demo's validation, against its
4096-spp reference frames: **{'PASS' if u['validation']['passed'] else 'FAIL'}**.

| threshold | value | limit | |
|---|---|---|---|
{th}

Read it with the caveat that this "unseen" humanoid is MakeHuman's skin under other names: the
recognition and retargeting are what is tested here, not a new body shape.
""")
    r = f.get("robot")
    if r:
        s = r["models"]
        rr = "\n".join(f"| {n} | {v['test_mae']:.4f} | {v['test_mae'] / s['static']['test_mae']:.2f} |" for n, v in s.items())
        out.append(f"""
## 4. The robot held out by animation (`reports/robot.md`)

RobotExpressive.glb (Blender-style names, A-pose, feet as IK targets under the root: canonical
motions refused with one line, its own 14 animations drive it), test animations {r['split']}:

| model | test error | vs static |
|---|---|---|
{rr}
""")
    out.append(f"\nRegenerate: `{command}` ({f['seconds']:.0f} s).\n")
    return "".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--work", type=Path, default=ROOT / "data" / "own")
    ap.add_argument("--out", type=Path, default=ROOT / "reports" / "own_character")
    ap.add_argument("--demo", type=Path, default=ROOT / "data" / "own" / "demo")
    ap.add_argument("--demo-data", type=Path, default=ROOT / "data" / "own" / "demo-data")
    ap.add_argument("--robot", type=Path, default=ROOT / "reports" / "robot.json")
    ap.add_argument("--spp", type=int, default=256)
    ap.add_argument("--ao-frames", type=int, default=6)
    a = ap.parse_args(argv)
    from aomitsuba.atomic import write_text
    from aomitsuba.character import load_character
    from aomitsuba.errors import AomitsubaError
    from aomitsuba.motion.cmu import cmu_library
    t0 = time.perf_counter()
    try:
        a.work.mkdir(parents=True, exist_ok=True)
        rv = _rig_variants()
        native = load_character("makehuman")
        m = cmu_library((3,), fps=10)
        motion = m.subset(np.linspace(0, m.n_frames - 1, 24).round().astype(int))
        f = {"namings": namings(a.work, native, motion, rv),
             "a_pose": a_pose(a.work, native, motion, rv, a.spp, a.ao_frames), "unseen": unseen(a.demo, a.demo_data)}
        if a.robot.is_file():
            f["robot"] = json.loads(a.robot.read_text())
        f["seconds"] = time.perf_counter() - t0
        command = "python scripts/own_character.py " + " ".join(argv if argv is not None else sys.argv[1:])
        write_text(a.out.with_suffix(".json"), json.dumps(f, indent=2) + "\n")
        write_text(a.out.with_suffix(".md"), markdown(f, command.strip()))
    except AomitsubaError as e:
        print(f"own_character: {e}", file=sys.stderr)
        return 1
    print(a.out.with_suffix(".md"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
