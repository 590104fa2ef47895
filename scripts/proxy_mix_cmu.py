#!/usr/bin/env python
"""Recombined poses (one frame's upper body on another's legs) as extra training frames: inner CV on training subjects.

    python scripts/proxy_mix_cmu.py --recombine data/cmu30.npz --frames 0::4 --out data/cmu30_mix.npz
    aomitsuba bake --character makehuman --motion data/cmu30_mix.npz --spp 128 --out data/cmu_mix_train128.zarr
    python scripts/proxy_mix_cmu.py --train data/cmu_train128.zarr --mix data/cmu_mix_train128.zarr [--out reports/proxy_mix_cmu]

Protocol: :mod:`experiments.proxy_mix` (written into the report); no test frame is read. The
first form writes the recombined motion of the training frames; the last writes OUT.md and OUT.json.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import _repo  # noqa: F401  (experiments/ at the repository root, see scripts/_repo.py)

from aomitsuba.bake.bake import parse_frames
from aomitsuba.errors import AomitsubaError
from aomitsuba.motion import Motion
from experiments import proxy_mix, write_report


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    ap.add_argument("--recombine", type=Path, help="a canonical motion (.npz) to recombine")
    ap.add_argument("--frames", default="::", help="its frames, start:stop:step (with --recombine)")
    ap.add_argument("--train", type=Path)
    ap.add_argument("--mix", type=Path)
    ap.add_argument("--out", type=Path)
    args = ap.parse_args(argv)
    command = " ".join(["python", "scripts/proxy_mix_cmu.py"] + (sys.argv[1:] if argv is None else list(argv)))
    try:
        if args.recombine is not None:
            if args.out is None:
                raise AomitsubaError("--recombine needs --out (the recombined motion's .npz)")
            motion = Motion.load(args.recombine)
            m = proxy_mix.recombine(motion.subset(parse_frames(args.frames, motion.n_frames, str(args.recombine))))
            m.save(args.out)
            print(f"wrote {args.out}: {m.n_frames} frames")
            return 0
        if args.train is None or args.mix is None:
            raise AomitsubaError("give --train and --mix (or --recombine)")
        res = proxy_mix.run(args.train, args.mix, log=lambda s: print(s, file=sys.stderr, flush=True))
        res["command"] = command
        out = args.out or Path("reports/proxy_mix_cmu")
        print(f"wrote {write_report(out, res, proxy_mix.markdown(res, command))}")
    except (AomitsubaError, ValueError) as e:
        print(f"proxy_mix_cmu: error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
