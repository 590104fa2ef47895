"""Convert the raw CMU clips (Character Creator BVH) into the shipped library file.

    python scripts/convert_cmu.py [--src ../shared/mocap/cmu] [--out aomitsuba/motion/data/cmu.npz]
"""

import argparse
import time
from pathlib import Path

from aomitsuba.motion.cmu import LIBRARY, convert_folder, write_library

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("--src", type=Path, default=Path(__file__).resolve().parents[2] / "shared/mocap/cmu")
ap.add_argument("--out", type=Path, default=LIBRARY)
ap.add_argument("--fps", type=float, default=30.0)
args = ap.parse_args()
t0 = time.perf_counter()
arrays = convert_folder(args.src, args.fps)
write_library(arrays, args.out)
print(f"wrote {args.out}: {len(arrays['clip'])} frames at {arrays['fps']:g} fps, "
      f"{args.out.stat().st_size / 1e6:.2f} MB, {time.perf_counter() - t0:.1f} s")
