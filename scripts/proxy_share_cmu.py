#!/usr/bin/env python
"""Spheres per vertex against error and speed: the proxy model's sphere lists cut per bone.

    python scripts/proxy_share_cmu.py --train data/cmu_train128.zarr --test data/cmu_test4096.zarr \
        [--out reports/proxy_share_cmu] [--replot]

Protocol and the default it chooses: :mod:`experiments.proxy_share` (written into the
report). Time it on a quiet machine: the default comes from its frames/s. Writes OUT.json, OUT.md
and OUT.png (error against frames/s, one point per share); ``--replot`` redraws OUT.md and OUT.png
from OUT.json.
"""

import argparse
import json
import sys
from pathlib import Path

import _repo  # noqa: F401  (experiments/ at the repository root, see scripts/_repo.py)

from aomitsuba.errors import AomitsubaError
from experiments import proxy_share, write_report


def figure(res: dict, path: Path) -> Path:
    """Held-out and inner-CV error against frames/s, each share labelled, the target marked."""
    from aomitsuba.validate.metrics import save_figure
    from aomitsuba.validate.plots import _plt
    plt = _plt()
    rows = res["rows"]
    fps = [r["frames_per_s"] for r in rows]
    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=100)
    ax.plot(fps, [r["held_out"]["mean_abs_error"] for r in rows], "o-", label="held-out subjects (test)")
    ax.plot(fps, [r["inner"] for r in rows], "s--", color="0.5", label="inner CV (training subjects only)")
    for i, r in enumerate(rows):
        ax.annotate(f"{r['share']:g} ({r['listed_per_vertex']:.0f}/v)", (r["frames_per_s"], r["held_out"]["mean_abs_error"]),
                    textcoords="offset points", xytext=(4, -13 if i % 2 else 6), fontsize=8)
    ax.axvline(res["target_fps"], color="C3", lw=0.8, ls=":", label=f"target {res['target_fps']:.0f} frames/s")
    if res["default"] is not None:
        d = next(r for r in rows if r["share"] == res["default"])
        ax.plot([d["frames_per_s"]], [d["held_out"]["mean_abs_error"]], "*", ms=14, color="C1", label="default")
    ax.set_xlabel("frames/s (Dr.Jit, 2 CPU cores, 13,380 vertices)")
    ax.set_ylabel("mean |AO error|")
    ax.set_title("Proxy model: sphere share (spheres listed per vertex) vs error and speed")
    ax.legend(fontsize=8)
    return save_figure(fig, path)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    ap.add_argument("--train", required=True, type=Path)
    ap.add_argument("--test", required=True, type=Path)
    ap.add_argument("--out", type=Path, default=Path("reports/proxy_share_cmu"))
    ap.add_argument("--replot", action="store_true")
    args = ap.parse_args(argv)
    json_path = args.out.with_name(args.out.name + ".json")
    try:
        if args.replot:
            res = json.loads(json_path.read_text())
        else:
            res = proxy_share.run(args.train, args.test, log=lambda s: print(s, file=sys.stderr))
    except (AomitsubaError, OSError, ValueError) as e:
        print(f"proxy_share_cmu: error: {e}", file=sys.stderr)
        return 1
    cmd = res.get("command") if args.replot else \
        " ".join(["python", "scripts/proxy_share_cmu.py"] + (sys.argv[1:] if argv is None else list(argv)))
    res["command"] = cmd
    print(f"wrote {write_report(args.out, res, proxy_share.markdown(res, cmd))}")
    print(f"wrote {figure(res, args.out.with_name(args.out.name + '.png'))}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
