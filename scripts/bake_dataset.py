#!/usr/bin/env python
"""Bake a scene's ground-truth dataset: synthesize/import its motions, bake, print a summary.

    python scripts/bake_dataset.py procedural                 # small, offline
    python scripts/bake_dataset.py makehuman --out data/mh.zarr
    python scripts/bake_dataset.py scenes/my.toml --spp 256   # override the scene's spp

Rerunning the same command resumes an interrupted bake (see aomitsuba/bake/bake.py).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene", help="scene name (scenes/NAME.toml) or path")
    ap.add_argument("--out", help="dataset directory (default: the scene's `out`)")
    ap.add_argument("--spp", type=int, help="override the scene's bake.spp")
    ap.add_argument("--frames", help="override the scene's bake.frames (A:B:S of every motion)")
    ap.add_argument("--variant", help="Mitsuba variant (default: the scene's, else automatic)")
    args = ap.parse_args(argv)

    from aomitsuba.bake.adaptive import scene_sampling
    from aomitsuba.bake.bake import bake
    from aomitsuba.bake.dataset import Dataset
    from aomitsuba.bake.scene import load_scene
    from aomitsuba.character import load_character
    from aomitsuba.errors import AomitsubaError
    try:
        scene = load_scene(args.scene)
        b = dict(scene.bake)
        out = Path(args.out or scene.out or f"data/{scene.name}.zarr")
        t0 = time.perf_counter()
        character = load_character(scene.character)
        motions = scene.load_motions()
        prep = time.perf_counter() - t0
        last = [0.0]

        def progress(p):
            now = time.perf_counter()
            if p.frames_this_run and (now - last[0] > 10 or p.frames_done == p.frames_total):
                last[0] = now
                rate = p.frames_this_run / p.seconds
                eta = (p.frames_total - p.frames_done) / rate if rate else float("nan")
                print(f"  {p.frames_done}/{p.frames_total} frames, {rate:.2f} frames/s, "
                      f"{p.rays_this_run / p.seconds / 1e6:.1f} M rays/s, ETA {eta / 60:.1f} min",
                      flush=True)

        s = bake(character, motions, out, scene_sampling(b, args.spp), b["seed"], args.frames or b["frames"],
                 b["sampler"], b["replicates"], args.variant or b["variant"], b["max_distance"],
                 b["ground"], b["chunk_frames"], progress)
        info = Dataset.open(out).info()
    except AomitsubaError as e:
        print(f"bake_dataset: error: {e}", file=sys.stderr)
        return 1
    print(json.dumps({"scene": scene.name, "dataset": str(out), "motions_seconds": round(prep, 2),
                      "frames_baked": s.frames_baked, "bake_seconds": round(s.seconds, 1),
                      "seconds_per_frame": round(s.seconds_per_frame, 4),
                      "rays_per_second": round(s.rays_per_second),
                      **{k: info[k] for k in ("frames", "planned_frames", "vertices", "spp", "target_error", "sampler",
                                              "character", "character_hash", "classes")}}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
