"""The limb check on every raw CMU clip: does MakeHuman's skin turn as the mocap bones do?

    python scripts/check_cmu_import.py [--src ../shared/mocap/cmu] [--out reports/cmu_import]

Per clip, 24 frames spread over the motion: for 12 limb segments (thighs, shins, feet, upper
arms, forearms, hands) the angle between the skin's turn (Kabsch over the bone's vertices)
and the BVH joint's turn from the T-pose reference, both relative to the head. Pass: median
<= 3 and max <= 10 degrees on every clip. A turn check cannot see a wrong reference pose
(skin and mocap turn from the same one), so hands and feet, which have no limb correction,
are also checked for *direction* against the mocap bone: bound 20 degrees (MakeHuman's and
the CC skeleton's T-poses differ there by ~10 degrees by design; the zero pose as reference
gives ~100). Writes OUT.json, OUT.md and OUT.png (previews of frames of four clips, posed as
`aomitsuba preview` does, for a person to look at).
"""

import argparse
import json
import time
from pathlib import Path

import numpy as np

from aomitsuba.character import load_character
from aomitsuba.validate.limbs import check_bvh

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("--src", type=Path, default=Path(__file__).resolve().parents[2] / "shared/mocap/cmu")
ap.add_argument("--out", type=Path, default=Path("reports/cmu_import"))
ap.add_argument("--frames", type=int, default=24)
ap.add_argument("--character", default="makehuman")
args = ap.parse_args()
PREVIEW = ("001_08.bvh", "007_05.bvh", "005_04.bvh", "006_02.bvh")

t0 = time.perf_counter()
character = load_character(args.character)
clips = {}
for path in sorted(args.src.glob("*.bvh")):
    r = check_bvh(character, path, args.frames)
    r["passed"] = r["median"] <= 3.0 and r["max"] <= 10.0 and r["direction"]["max"] <= 20.0
    clips[path.name] = r
    print(f"{path.name}: median {r['median']:.2f} max {r['max']:.2f} deg ({r['worst_limb']}), "
          f"direction max {r['direction']['max']:.1f}"
          f"{'' if r['passed'] else '  FAIL'}")
med = [r["median"] for r in clips.values()]
mx = [r["max"] for r in clips.values()]
command = "python scripts/check_cmu_import.py" + (
    f" --character {args.character} --out {args.out}" if args.character != "makehuman" else "")
summary = {"command": command, "character": args.character,
           "frames_per_clip": args.frames, "clips": clips, "n_clips": len(clips),
           "passed": all(r["passed"] for r in clips.values()),
           "median_of_medians": float(np.median(med)), "worst_median": float(max(med)),
           "worst_max": float(max(mx)),
           "worst_direction": float(max(r["direction"]["max"] for r in clips.values())), "seconds": time.perf_counter() - t0}
args.out.parent.mkdir(parents=True, exist_ok=True)
args.out.with_suffix(".json").write_text(json.dumps(summary, indent=1) + "\n")
lines = ["# CMU import: the limb check on the raw clips", "",
         f"`{summary['command']}` ({summary['seconds']:.0f} s). Character `{args.character}`; "
         f"{args.frames} frames per clip; angle between the skin's and the mocap joint's turn from "
         "the T-pose reference, relative to the head, over 12 limb segments. Pass: median <= 3, "
         "max <= 10 degrees on every clip, and hands/feet point along the mocap bones within 20 "
         "degrees (the skeletons' own T-pose difference there is ~10; a wrong reference pose "
         "gives ~100).", "",
         f"**{'PASS' if summary['passed'] else 'FAIL'}** on {sum(r['passed'] for r in clips.values())}"
         f"/{len(clips)} clips; median of the clip medians {summary['median_of_medians']:.2f} deg, "
         f"worst clip median {summary['worst_median']:.2f}, worst single angle {summary['worst_max']:.2f}; direction of hands/feet at worst "
         f"{summary['worst_direction']:.1f} deg.",
         "", "| clip | turn median (deg) | turn max (deg) | worst limb | hand/foot direction max (deg) |",
         "|---|---:|---:|---|---:|"]
lines += [f"| {n} | {r['median']:.2f} | {r['max']:.2f} | {r['worst_limb']} | {r['direction']['max']:.1f} |"
          for n, r in clips.items()]
lines += ["", f"![MakeHuman posed by frames of {', '.join(PREVIEW)}]({args.out.name}.png)", ""]
args.out.with_suffix(".md").write_text("\n".join(lines) + "\n")

# Previews: four frames from each of four clips (climb, walk, dance, dribble) in one picture.
from aomitsuba.character.preview import framing_camera, render_preview  # noqa: E402
from aomitsuba.motion.bvh import read_bvh  # noqa: E402
from aomitsuba.motion.retarget import skin  # noqa: E402
from aomitsuba.motion.transfer import bvh_to_motion  # noqa: E402
from aomitsuba.validate.raster import Rasterizer  # noqa: E402
from aomitsuba.validate.srgb import write_png  # noqa: E402

tiles = []
with Rasterizer(192, 256, backend="pyrender") as r:
    for name in PREVIEW:
        frames = clips[name]["frames"][2::6][:4]
        verts, normals = skin(character, bvh_to_motion(read_bvh(args.src / name)), frames)
        row = [render_preview(r, v, n, character.faces, framing_camera(v, 192, 256))
               for v, n in zip(verts, normals)]
        tiles.append(np.concatenate(row, axis=1))
write_png(args.out.with_suffix(".png"), np.concatenate(tiles, axis=0))
print(f"{'PASS' if summary['passed'] else 'FAIL'}: wrote {args.out}.json/.md")
