#!/usr/bin/env python
"""Your own character, first class: the evidence that a user's rig is as good a citizen as MakeHuman.

    python scripts/own_character.py [--work data/own] [--out reports/own_character] \
        [--demo data/own/demo] [--robot reports/robot.json] [--spp 256] [--ao-frames 6]

Protocol (written before any figure below was seen; the split of each part is fixed here):

1. **Namings.** MakeHuman (its CMU-named rig) written as a glb under every built-in naming
   (``scripts/rig_variants.py``: Mixamo in centimetres under a 0.01 armature, unprefixed
   Mixamo, Unreal, VRM, Character Creator, Blender-style; end bones and helpers added; the palm
   folded into the hand where the naming has no palm bone), in MakeHuman's own bind pose (its
   mesh exactly; an A-pose), then loaded as a user's file is, with no map. Per naming: what
   recognition found, and the posed skin on 24 frames of CMU subject 3 (the shipped library)
   against the native path posed with what the file carries (its top-4 weights, the T-pose
   recognition made), with the joints the naming does not play one to one held still
   (``DIFFERS``; bound: 1e-5 m); then against the plain native path (MakeHuman's weights and
   hand-made T-pose file) as the library plays every joint, for the file in its bind pose and
   for the file rebound in MakeHuman's T-pose (the demo's file): what recognition's T-pose, the
   four influences, the palm and a rebound mesh are worth.
2. **A-pose.** The Mixamo file rebound in MakeHuman's T-pose, and the same with each upper arm
   turned 45 degrees down (``rig_variants.py --apose``): recognition must call the second an
   A-pose and bring it back to the T-pose at load. The posed skins against each other on the same
   frames (the skin no arm bone moves: bound 1e-5 m), and the AO baked at ``--spp`` on
   ``--ao-frames`` of them (same seeds): A-pose against T-pose file, and T-pose file against
   the native path.

   *Protocol change after a look (say so plainly):* the first run wrote part 1 in MakeHuman's
   T-pose and compared against the plain native path: 2.7 cm everywhere, which is the rebinding
   (a mesh skinned to another rest pose and skinned again) and the four influences, not
   recognition; and part 2 used MakeHuman's bind pose as the A-pose, which measures the distance
   between two T-poses (recognition's and MakeHuman's hand-made file: 21 mm median), not the
   A-pose handling. Both are still reported as such (part 1's last two columns).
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


def _load(path):
    from aomitsuba.character import load_character
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_character(str(path))


def _as_written(native, ch, rv, naming):
    """``native`` as the ``naming`` variant ``ch`` carries it: the file's skin weights (top 4, the
    palm folded into the hand where the naming has no palm bone) and the T-pose recognition gave
    ``ch`` (a folded bone: none of its own)."""
    from aomitsuba.export.rig import rig_weights
    merge = [b for b in rv.MERGE.get(naming, ()) if b in native.skeleton.names]
    tpose = np.tile(np.eye(3), (len(native.skeleton), 1, 1))
    for j, name in enumerate(native.skeleton.names):
        bone = rv.RENAMES[naming].get(name, name)
        if name not in merge and bone in ch.skeleton.names:
            tpose[j] = ch.tpose[ch.skeleton.index(bone)]
    return dataclasses.replace(native, weights=rig_weights(native, merge).astype(np.float32), tpose=tpose)


def namings(work: Path, native, motion, rv) -> dict:
    from aomitsuba.motion.retarget import skin
    base = skin(native, motion, backend="numpy")[0]
    out = {}
    for naming in rv.RENAMES:
        path = work / f"makehuman-{naming}-bind.glb"
        path.write_bytes(rv.variant_glb(native, naming, bind=True))   # MakeHuman's bind pose: its mesh
        ch = _load(path)
        h = ch.humanoid
        ref = _as_written(native, ch, rv, naming)
        held = rv.hold_still(motion, rv.DIFFERS[naming])
        d_held = np.linalg.norm(skin(ch, held, backend="numpy")[0] - skin(ref, held, backend="numpy")[0], axis=-1)
        d_full = np.linalg.norm(skin(ch, motion, backend="numpy")[0] - base, axis=-1)
        tpath = work / f"makehuman-{naming}.glb"
        tpath.write_bytes(rv.variant_glb(native, naming))                # rebound in MakeHuman's T-pose
        t = _load(tpath)
        d_t = np.linalg.norm(skin(t, motion, backend="numpy")[0] - base, axis=-1)
        why = {}
        for w in h.ignored.values():
            why[w] = why.get(w, 0) + 1
        out[naming] = {"file_bytes": path.stat().st_size, "bones": len(ch.skeleton), "vertices": ch.n_vertices,
                       "naming_found": h.naming, "rest": h.rest, "mapped": len(h.joint_map), "ignored": why,
                       "problems": list(h.problems), "missing": list(h.missing),
                       "held_still": list(rv.DIFFERS[naming]), "max_m_held": float(d_held.max()),
                       "max_m_full": float(d_full.max()), "median_m_full": float(np.median(d_full)),
                       "tpose_rest": {"naming_found": t.humanoid.naming, "rest": t.humanoid.rest,
                                      "max_m": float(d_t.max()), "median_m": float(np.median(d_t))}}
        print(f"{naming}: {h.naming}, {len(h.joint_map)} mapped, held {d_held.max():.2e} m, "
              f"as played {d_full.max():.4f} m, T-pose rest {d_t.max():.4f} m")
    return out


def a_pose(work: Path, native, motion, rv, spp: int, n_ao: int) -> dict:
    from aomitsuba.bake.ao import vertex_ao
    from aomitsuba.motion.retarget import skin
    path = work / "makehuman-mixamo-apose.glb"
    path.write_bytes(rv.variant_glb(native, "mixamo", a_pose=True))
    ch = _load(path)
    tpose = _load(work / "makehuman-mixamo.glb")        # the same file with its rest arms level
    v0, n0 = skin(tpose, motion, backend="numpy")
    v1, n1 = skin(ch, motion, backend="numpy")
    vn, nn = skin(native, motion, backend="numpy")
    d = np.linalg.norm(v1 - v0, axis=-1)
    arms = [native.skeleton.index(n) for n in native.skeleton.names
            if any(t in n for t in ("Arm", "Hand", "Finger", "Thumb"))]
    still = native.weights[:, arms].sum(1) == 0          # the skin no arm bone moves
    frames = np.linspace(0, motion.n_frames - 1, n_ao).round().astype(int)
    ao = {k: [] for k in ("t_pose", "a_pose", "native")}
    se = []
    for f in frames:
        for key, (v, n) in (("t_pose", (v0[f], n0[f])), ("a_pose", (v1[f], n1[f])), ("native", (vn[f], nn[f]))):
            a, s = vertex_ao(v, n, native.faces, spp, seed=0, frame_key=int(f))
            ao[key].append(a)
            if key == "t_pose":
                se.append(s)
    ao = {k: np.stack(v) for k, v in ao.items()}
    h = ch.humanoid
    return {"rest": h.rest, "arm_angle_deg": h.arm_angle, "naming_found": h.naming,
            "tpose_rest_found": tpose.humanoid.rest,
            "vertex_max_m": float(d.max()), "vertex_median_m": float(np.median(d)),
            "vertex_p99_m": float(np.percentile(d, 99)), "share_over_1mm": float((d > 1e-3).mean()),
            "still_share": float(still.mean()), "still_max_m": float(d[:, still].max()),
            "ao_frames": frames.tolist(), "spp": spp,
            "ao_mae_apose_vs_tpose": float(np.abs(ao["a_pose"] - ao["t_pose"]).mean()),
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
    run = json.loads((demo / "demo.json").read_text()) if (demo / "demo.json").is_file() else None
    return {"dataset": str(sets[0]), "train_frames": int(train.sum()), "test_frames": int(test.sum()),
            "demo_run": run,
            "spp": ds.attrs.get("spp"), "models": rows, "default_vs_static": dflt / st,
            "global_linear_vs_default": rows["global linear"]["test_mae"] / dflt,
            "validation": {"passed": metrics.get("passed"),
                           "thresholds": {n: {"value": t.get("value"), "limit": t.get("limit"), "passed": t.get("passed")}
                                          for n, t in metrics.get("thresholds", {}).items()}}}


def markdown(f: dict, command: str) -> str:
    rows = "\n".join(
        f"| {n} | {r['naming_found']} | {r['rest']} | {r['bones']} | {r['mapped']} | "
        f"{', '.join(f'{k} {v}' for k, v in r['ignored'].items()) or '-'} | {r['max_m_held']:.1e} | "
        f"{r['max_m_full'] * 1000:.1f} / {r['median_m_full'] * 1000:.2f} | "
        f"{r['tpose_rest']['max_m'] * 1000:.1f} / {r['tpose_rest']['median_m'] * 1000:.2f} |"
        for n, r in f["namings"].items())
    a = f["a_pose"]
    out = [f"""# Your own character: any humanoid rig, no map

Protocol and commands: `scripts/own_character.py` (written before the figures; one change after a
look, said in its docstring and below). Machine: this project's 2-core machine, shared; the
figures are geometric and AO errors, not timings.

## 1. Every built-in naming loads as the same humanoid

MakeHuman (13,380 vertices, 31 bones) written as a glb under each naming (`scripts/rig_variants.py
--bind`: renamed bones, end bones and helpers added, the palm folded into the hand where the
naming has no palm bone; Mixamo in centimetres under a 0.01 armature scale), in MakeHuman's own
bind pose (its mesh exactly; an A-pose, which recognition finds), loaded with no map. Posed by 24
frames of CMU subject 3. "Held": against the native path posed with what the file carries (its
top-4 weights, the T-pose recognition made), the joints the naming does not play one to one held
still (the palm; hip joints where the naming has none; bound 1e-5 m). The last two columns
against the plain native path (MakeHuman's weights and its hand-made T-pose file) with every
joint as the library plays it: for this file, and for the same naming rebound in MakeHuman's
T-pose (`rig_variants.py` without `--bind`: the demo's file). They measure what the choice of
T-pose (recognition's against MakeHuman's file), four influences, the palm's own turn and
rebinding a mesh to another rest pose are worth, not recognition.

| naming | found | rest | bones | mapped | ignored | max diff held (m) | as played, bind-pose file: max / median (mm) | as played, T-pose file: max / median (mm) |
|---|---|---|---|---|---|---|---|---|
{rows}

*Protocol change after a look:* the first run wrote these files in MakeHuman's T-pose and compared
them against the plain native path (the last column: 2.7 cm), which mixes rebinding and
the four influences with recognition; the held comparison above isolates recognition.

## 2. An A-pose rig is brought to the T-pose at load

The Mixamo file in MakeHuman's T-pose (recognised: {a['tpose_rest_found']}), and the same with each
upper arm turned 45 degrees down (`rig_variants.py --apose`): recognised as **{a['rest']}**
({a['naming_found']} naming; upper arms {a['arm_angle_deg']:.1f} degrees below the horizontal), turned
back to a T-pose at load. Posed by the same frames, against the T-pose file: the skin no arm bone
moves ({100 * a['still_share']:.0f} % of the vertices) at most {a['still_max_m']:.1e} m apart (bound
1e-5); all vertices median {a['vertex_median_m'] * 1000:.3f} mm, 99th percentile
{a['vertex_p99_m'] * 1000:.1f} mm, max {a['vertex_max_m'] * 1000:.1f} mm
({100 * a['share_over_1mm']:.1f} % of vertex-frames over 1 mm: an arm mesh skinned down to an A-pose and
back is not the same mesh near the shoulder). AO on {len(a['ao_frames'])} frames at {a['spp']} spp, same
seeds: A-pose file against T-pose file {a['ao_mae_apose_vs_tpose']:.4f} mean abs (the GT noise at this
spp is {a['gt_noise_mae']:.4f}); the T-pose file against the plain native path
{a['ao_mae_tpose_vs_native']:.4f}.
"""]
    u = f.get("unseen")
    if u:
        mrows = "\n".join(f"| {n} | {r['test_mae']:.4f} | {r['test_mae'] / u['models']['static']['test_mae']:.2f} | "
                          f"{r['model_bytes']:,} |" for n, r in u["models"].items())
        th = "\n".join(f"| {n} | {'-' if t['value'] is None else format(t['value'], '.4g')} | {t['limit']} | "
                       f"{'skipped' if t['passed'] is None else ('pass' if t['passed'] else 'FAIL')} |"
                       for n, t in u["validation"]["thresholds"].items())
        d = u.get("demo_run")
        timing = "" if not d else (
            f"\n\nThe demo's run ({d['vertices']:,} vertices, `demo.json`): {d['total_s'] / 60:.1f} minutes on "
            f"{d['cpus']} cores, of which " + ", ".join(
                f"{k} {(b - a):.0f} s" for (k, a), b in zip(d["stage_start_s"].items(),
                                                          list(d["stage_start_s"].values())[1:] + [d["total_s"]]))
            + ".")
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
4096-spp reference frames: **{'PASS' if u['validation']['passed'] else 'FAIL'}**.{timing}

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
