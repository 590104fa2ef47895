#!/usr/bin/env python
"""A user's own glTF character end to end: RobotExpressive.glb over its own 14 animations.

    python scripts/robot_report.py [--robot ../shared/characters/RobotExpressive.glb] \
        [--spp 256] [--fps 30] [--work data/robot] [--out reports/robot]

Protocol in :mod:`experiments.robot`. Writes OUT.md, OUT.json and a few of the
validation report's images (OUT/*.png); the bake, models, exported files and the full
validation report stay under --work.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
from pathlib import Path

import _repo  # noqa: F401  (experiments/ at the repository root, see scripts/_repo.py)

from aomitsuba.atomic import write_text
from aomitsuba.errors import AomitsubaError

ROOT = Path(__file__).resolve().parents[1]


def _md(f: dict, command: str, images: list[str]) -> str:
    s = f["models"]
    rows = "\n".join(f"| {n} | {r['test_mae']:.4f} | {r['test_mae'] / s['static']['test_mae']:.2f} | "
                     f"{r['train_mae']:.4f} | {r['model_bytes']:,} |" for n, r in s.items())
    ex = "\n".join(f"| {q} | {e['bytes']:,} | {e['added_bytes']:+,} | {'yes' if e['normalize_weights'] else 'no'} | "
                   f"{e['max_abs_diff_vs_f32_on_test']:.4f} | {e.get('validator', 'not run')} |"
                   for q, e in f["exports"].items())
    kept = next(iter(f["exports"].values()))
    anims = ", ".join(f"{a} {n}" for a, n in f["animations"].items())
    bake = (f"{f['bake_seconds']} s on this machine's 2 shared cores" if f["frames_baked_this_run"] == f["frames"]
            else "resumed from an earlier run (no bake time measured here)")
    st, gl_, cl = (s[k]["test_mae"] for k in ("static", "global linear", "clustered K=5 D=5"))
    px = s.get("proxy (the default)")
    reading = (f"\n**Reading.** On three animations it never saw, the clustered model removes "
               f"{100 * (1 - cl / st):.0f} % of static AO's error (global linear {100 * (1 - gl_ / st):.0f} %); on "
               f"its training animations it errs {s['clustered K=5 D=5']['train_mae']:.4f}. Eleven clips "
               "of one robot are little pose data, and the held-out clips (walking, waving, nodding) "
               "hold poses the others do not. ")
    if px:
        reading += (f"The proxy-sphere model (`aomitsuba fit`'s default; {px['summary']}; its body parts from "
                    f"the rig's recognised Blender-style names, `aomitsuba character info`) errs "
                    f"{px['test_mae']:.4f}, {px['test_mae'] / st:.2f}x static: its inputs are the body's "
                    "geometry, which the held-out clips share with the training ones, not the joint angles, "
                    "which they do not. It is the model exported and validated below. ")
    val = f.get("validation")
    vtext = ""
    if val:
        th = "\n".join(f"| {n} | {'-' if t['value'] is None else format(t['value'], '.4g')} | {t['limit']:g} | "
                       f"{'skipped' if t['passed'] is None else ('pass' if t['passed'] else 'FAIL')} |"
                       for n, t in val["thresholds"].items())
        vtext = (f"\n## Validation (`aomitsuba.validate`, default thresholds, hold-out = the test animations)\n\n"
                 f"Verdict: **{'PASS' if val['passed'] else 'FAIL'}** over the measured thresholds. The "
                 "defaults were set for MakeHuman on the synthetic library (`aomitsuba/validate/thresholds.py`); "
                 "nothing was tuned for the robot, and the figures are what this model does on unseen clips.\n\n"
                 f"| threshold | value | limit | |\n|---|---|---|---|\n{th}\n\n"
                 + "".join(f"![]({i}) " for i in images) + "\n\n"
                 "Images (from the full report under `--work`): Mitsuba per-pixel reference, ground-truth "
                 "per-vertex AO, the model, and the model's error, of a test frame.\n")
    return f"""# Your own character: RobotExpressive.glb over its own animations

`{os.path.relpath(f['file'], ROOT)}` ({f['file_bytes']:,} bytes, CC0): {f['primitives']} triangle primitives,
{f['source_vertices']:,} vertices, welded into one skin of **{f['vertices']:,} vertices** and
{f['triangles']:,} triangles over {f['joints']} joints (rigid parts skinned to the joint they hang under,
weights normalized; bones mapped by name, see `aomitsuba character info`). Its {len(f['animations'])} animations as native motions at {f['fps']:g} fps:
**{f['frames']} frames** ({anims}); pose features: {f['features']} numbers per frame (6D rotations and
head offsets of the 42 non-root joints).

Bake: {f['spp']} spp, {bake}; ground-truth noise (mean per-vertex standard error)
{f['gt_noise_mean_std_error']:.4f}.

Protocol (fixed before scoring, `experiments/robot.py`): {f['split']}
({f['test_frames']} test frames, {f['train_frames']} training frames). Mean absolute per-vertex AO
error on the test frames against the {f['spp']}-spp bake:

| model | test error | vs static | train error | model bytes (npz) |
|---|---|---|---|---|
{rows}
{reading}
The glTF file keeps the coefficients per *source* vertex ({f['source_vertices']:,}: the flat-shaded
robot duplicates every corner per face), about four times the welded vertices the model has.

## Back into the file (`aomitsuba export MODEL --format gltf --into RobotExpressive.glb`)

| coefficients | file bytes | added | --normalize-weights | max abs AO diff vs f32 (test) | Khronos validator |
|---|---|---|---|---|---|
{ex}

Kept in the copy: {kept['kept']['meshes']} meshes, {kept['kept']['materials']} materials,
{kept['kept']['skins']} skins, {kept['kept']['animations']} animations, {kept['kept']['nodes']} nodes,
{kept['morph_targets']} morph targets. The source file itself fails the validator on its skin weights
(ACCESSOR_WEIGHTS_NON_NORMALIZED, sums up to 1.75); without `--normalize-weights` the copy has those
errors and no others, with it none.
{vtext}
Regenerate: `{command}` ({f['seconds']} s for bake, fits and exports).
"""


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--robot", type=Path, default=ROOT.parent / "shared" / "characters" / "RobotExpressive.glb")
    p.add_argument("--spp", type=int, default=256)
    p.add_argument("--fps", type=float, default=30.0)
    p.add_argument("--work", type=Path, default=ROOT / "data" / "robot")
    p.add_argument("--out", type=Path, default=ROOT / "reports" / "robot")
    p.add_argument("--no-validate", action="store_true")
    a = p.parse_args(argv)
    from experiments.robot import run
    try:
        if not a.robot.is_file():
            raise AomitsubaError(f"{a.robot}: no such file (RobotExpressive.glb lives in ../shared/characters)")
        figures = run(a.robot, a.work, a.work, a.spp, a.fps, validate=not a.no_validate)
    except AomitsubaError as e:
        print(f"robot_report: error: {e}", file=sys.stderr)
        return 1
    a.out.mkdir(parents=True, exist_ok=True)
    images = []
    img = a.work / "validate" / "img"
    if img.is_dir():
        for kind in ("reference", "gt", "model", "model_vs_gt"):
            found = sorted(img.glob(f"*_three_quarter_{kind}.png")) or sorted(img.glob(f"*_{kind}.png"))
            if found:
                shutil.copy(found[0], a.out / found[0].name)
                images.append(f"{a.out.name}/{found[0].name}")   # relative to OUT.md
    command = "python scripts/robot_report.py" + "".join(
        f" --{k} {v}" for k, v in (("spp", a.spp), ("fps", a.fps)) if v != p.get_default(k))
    write_text(a.out.with_suffix(".json"), json.dumps(figures, indent=1, default=str) + "\n")
    write_text(a.out.with_suffix(".md"), _md(figures, command, images))
    print(a.out.with_suffix(".md"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
