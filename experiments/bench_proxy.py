"""Where the proxy model's evaluation time goes: frames/s against the number of spheres.

    python scripts/bench_proxy.py --model MODEL.npz --dataset DS.zarr [--out reports/bench_proxy]

Times the Dr.Jit kernel (best of 3 over the dataset's frames, after a warm-up that compiles
it) with the model's first S spheres for several S (S = 0: the constant term only; the
compiler then drops the skinning too), and the paper's clustered (5,5) and static models fitted on the same frames in
the same run (a peer: these machines are noisy, compare ratios). Writes OUT.md and OUT.json.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
from dataclasses import replace
from pathlib import Path

from aomitsuba.atomic import write_text
from aomitsuba.errors import AomitsubaError
from aomitsuba.export import load_model_file as load_model
from aomitsuba.model import ClusteredAO, StaticAO
from aomitsuba.model.data import load_training_data, skin_inputs_of
from aomitsuba.model.evaluate import seconds_per_frame
from aomitsuba.model.sphere_kernel import pairs_per_vertex
from aomitsuba.model.spheres import IGNORED


def _fps(model, x) -> float:
    return 1.0 / seconds_per_frame(model, x)


def with_spheres(model, n: int):
    """The model evaluating only its first ``n`` spheres (same coefficients: a timing probe)."""
    r = model.rig_
    rig = replace(r, sphere_bone=r.sphere_bone[:n], sphere_center=r.sphere_center[:n],
                  sphere_radius=r.sphere_radius[:n], sphere_group=r.sphere_group[:, :n])
    out = type(model)(rig, model.ridge, model.sphere_share)
    out.coef_, out.ridge_, out.rig_ = model.coef_, model.ridge_, rig
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    ap.add_argument("--model", required=True, type=Path)
    ap.add_argument("--dataset", required=True, type=Path)
    ap.add_argument("--out", type=Path, default=Path("reports/bench_proxy"))
    args = ap.parse_args(argv)
    try:
        model = load_model(args.model)
        x, ao = load_training_data(args.dataset)[:2]
        skin, _ = skin_inputs_of(args.dataset)
    except AomitsubaError as e:
        print(f"bench_proxy: error: {e}", file=sys.stderr)
        return 1
    s_all = len(model.rig_.sphere_bone)
    rows = []
    for n in sorted({0, 1, 12, 24, 48, s_all}):
        m = with_spheres(model, n) if n < s_all else model
        rows.append({"spheres": n, "pairs_per_vertex": pairs_per_vertex(m.rig_, IGNORED), "frames_per_s": _fps(m, skin)})
    peers = {"clustered(5,5)": _fps(ClusteredAO(5, 5).fit(x, ao), x), "static": _fps(StaticAO().fit(x, ao), x)}
    v = int(ao.shape[1])
    lo, hi = rows[1], rows[-1]
    ns = 1e9 * (1 / hi["frames_per_s"] - 1 / lo["frames_per_s"]) / ((hi["pairs_per_vertex"] - lo["pairs_per_vertex"]) * v)
    res = {"model": str(args.model), "dataset": str(args.dataset), "frames": int(len(x)), "vertices": v,
           "sphere_share": model.sphere_share, "rows": rows, "peers": peers, "ns_per_pair": ns,
           "machine": platform.platform(),
           "command": " ".join(["python", "scripts/bench_proxy.py"] + (sys.argv[1:] if argv is None else argv))}
    md = ["# Proxy model: evaluation time against the number of spheres", "",
          f"{res['frames']} frames x {v} vertices, Dr.Jit LLVM on this machine ({res['machine']}), best of 3. "
          f"The model is the demo's (`make demo` writes it): sphere share {model.sphere_share}, so a vertex "
          "evaluates only its bone's list; the first S spheres of its rig are kept in each row.", "",
          "| spheres S | (vertex, sphere) pairs evaluated / vertex | frames/s |", "|---:|---:|---:|"]
    md += [f"| {r['spheres']} | {r['pairs_per_vertex']:.1f} | {r['frames_per_s']:.0f} |" for r in rows]
    md += ["", "(0 spheres: the constant term only; the compiler drops the skinning then.)"]
    md += ["", "Peers in the same run: " + ", ".join(f"{k} {f:.0f} frames/s" for k, f in peers.items()) + ".", "",
           f"Each evaluated (vertex, sphere) pair costs about {ns:.2f} ns (slope between S = 1 and {s_all}); "
           f"1000 frames/s on this CPU allows about "
           f"{lo['pairs_per_vertex'] + (1e-3 - 1 / lo['frames_per_s']) / (ns * 1e-9 * v):.0f} pairs per vertex. "
           "`reports/proxy_share_cmu.md` charts the share against error and speed.", "",
           f"Regenerate: `{res['command']}`.", ""]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_text(args.out.with_name(args.out.name + ".json"), json.dumps(res, indent=2))
    write_text(args.out.with_name(args.out.name + ".md"), "\n".join(md))
    print(f"wrote {args.out}.md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
