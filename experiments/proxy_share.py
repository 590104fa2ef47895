"""How many spheres a vertex needs: the proxy model with its sphere lists cut per bone.

Protocol (fixed before any held-out score of a cut model was seen; while designing it, inner
scores -- training subjects only -- of a first ranking by each sphere's mean occlusion were
seen, and led to ranking by its spread, :func:`aomitsuba.model.spheres.sphere_relevance`):
the data and folds of :mod:`.subject_holdout`; ``ProxyAO(rig, sphere_share=x)`` for x in
:data:`SHARES`.
- Inner score (training subjects only; it states the cost, the speed rule below chooses): leave one subject out over the five subjects' *training*
  frames (fit on four, ridge fixed at 1e-5 -- ``ProxyAO``'s least-squares fit: the occlusion
  coefficients held <= 0 and, since 2026-12-15, the frames' mirror poses too --, spheres ranked
  on their frames; mean abs error on
  the fifth's training frames, pooled). The test frames are other clips at 4096 spp.
- Speed: each share's model fitted on all training frames, frames/s of its Dr.Jit kernel on
  the test frames' skin inputs (best of 3, this run; share 1 is the peer), and the (vertex,
  sphere) pairs per vertex its cells evaluate.
- Default: the largest share whose frames/s is at least 1100 in this run (issue 14's 1000 with
  a 10 % margin: one model's timing varies by about that much between runs on these
  machines); what that costs in inner score against share 1 is reported.
- Held-out errors (the subject_holdout protocol: ``ProxyAO``'s least-squares fit, scored on the test
  frames of the subject left out) are reported for every share and choose nothing.
"""

from __future__ import annotations

import numpy as np

from aomitsuba.model.evaluate import seconds_per_frame
from aomitsuba.model.proxy import ProxyAO
from aomitsuba.model.sphere_kernel import cells, pairs_per_vertex
from aomitsuba.model.spheres import IGNORED

from . import protocol_markdown
from .proxy_holdout import LEAST_SQUARES, TARGETS, load_holdout, scores

SHARES = (1.0, 0.99, 0.98, 0.95, 0.9, 0.8)
INNER_RIDGE = 1e-5
TARGET_FPS = 1000.0
MARGIN = 1.1


def run(train_path, test_path, shares=SHARES, log=print) -> dict:
    """Inner scores, speed, the default and held-out errors per share (JSON-able)."""
    d = load_holdout(train_path, test_path)
    subjects = sorted(set(d.subjects_test))
    rows = []
    for x in shares:
        row = {"share": x}
        inner = 0.0
        for s in subjects:
            fit, val = d.subjects_train != s, d.subjects_train == s
            m = ProxyAO(d.rig, ridge=INNER_RIDGE, sphere_share=x, loss=LEAST_SQUARES).fit(d.skin_train[fit], d.ao_train[fit])
            inner += float(np.abs(m.predict(d.skin_train[val]) - d.ao_train[val]).sum())
        row["inner"] = inner / d.ao_train.size
        e = np.zeros(d.ao_test.shape, np.float32)
        for s in subjects:
            tr, te = d.subjects_train != s, d.subjects_test == s
            m = ProxyAO(d.rig, sphere_share=x, loss=LEAST_SQUARES).fit(d.skin_train[tr], d.ao_train[tr], groups=d.groups[tr])
            e[te] = np.abs(m.predict(d.skin_test[te]) - d.ao_test[te])
        row["held_out"] = scores(e, d)
        log(f"share {x}: inner {row['inner']:.4f}, held out {row['held_out']['mean_abs_error']:.4f}")
        rows.append(row)
    for row in rows:     # timings last, one after another, nothing else fitted in between
        m = ProxyAO(d.rig, sphere_share=row["share"], loss=LEAST_SQUARES).fit(d.skin_train, d.ao_train, groups=d.groups)
        row.update(frames_per_s=1.0 / seconds_per_frame(m, d.skin_test), pairs_per_vertex=pairs_per_vertex(m.rig_, IGNORED),
                   listed_per_vertex=float(m.rig_.listed().mean()),
                   cells=len(cells(m.rig_.sphere_group, m.rig_.vertex_bone, IGNORED)))
        log(f"share {row['share']}: {row['frames_per_s']:.0f} frames/s, {row['pairs_per_vertex']:.1f} pairs/vertex, "
            f"{row['cells']} cells")
    fast = [r for r in rows if r["frames_per_s"] >= MARGIN * TARGET_FPS]
    default = max(fast, key=lambda r: r["share"])["share"] if fast else None
    return {"train": {"path": str(train_path), "frames": int(len(d.ao_train))},
            "test": {"path": str(test_path), "frames": int(len(d.ao_test)), "gt_noise": d.gt_noise},
            "vertices": int(d.ao_test.shape[1]), "spheres": int(len(d.rig.sphere_bone)),
            "rows": rows, "default": default, "target_fps": TARGET_FPS, "margin": MARGIN, "targets": TARGETS}


def markdown(res: dict, command: str) -> str:
    """The report page of :func:`run`'s result."""
    full = next(r for r in res["rows"] if r["share"] == 1.0)
    out = ["# Proxy model: spheres per vertex against error and speed (CMU, held out by subject)", "",
           f"Train {res['train']['frames']} frames (128 spp), test {res['test']['frames']} frames "
           f"(4096 spp, GT noise {res['test']['gt_noise']:.4f}); {res['vertices']} vertices, {res['spheres']} spheres.",
           "", "## Protocol", "", protocol_markdown(__doc__), "", "## Results", "",
           "| share | spheres listed / vertex | pairs evaluated / vertex | cells | frames/s | x share 1 "
           "| inner error (training subjects) | held-out error | hands | walk clips |",
           "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in res["rows"]:
        h = r["held_out"]
        mark = "**" if r["share"] == res["default"] else ""
        out.append(f"| {mark}{r['share']}{mark} | {r['listed_per_vertex']:.1f} | {r['pairs_per_vertex']:.1f} | {r['cells']} "
                   f"| {r['frames_per_s']:.0f} | {r['frames_per_s'] / full['frames_per_s']:.2f} | {r['inner']:.4f} "
                   f"| {h['mean_abs_error']:.4f} | {h['hands']:.4f} | {h['walk']:.4f} |")
    if res["default"] is None:
        out += ["", f"No share reached {res['margin'] * res['target_fps']:.0f} frames/s in this run."]
    else:
        d = next(r for r in res["rows"] if r["share"] == res["default"])
        out += ["", f"**Default: share {res['default']}** (the largest with >= {res['margin'] * res['target_fps']:.0f} "
                f"frames/s in this run): {d['frames_per_s']:.0f} frames/s against {full['frames_per_s']:.0f} with every sphere "
                f"({d['frames_per_s'] / full['frames_per_s']:.2f}x), inner error {d['inner']:.4f} against "
                f"{full['inner']:.4f} ({100 * (d['inner'] / full['inner'] - 1):+.1f} %)."]
    out += ["", "Spheres listed: the mean length of a vertex's bone list; pairs evaluated: what the kernel "
            "computes, each cell of bones (`aomitsuba.model.sphere_kernel.cells`) running the union of its "
            "bones' lists. frames/s: Dr.Jit LLVM on this machine's CPU cores, all vertices, batch of every "
            "test frame.", "", "![error against frames/s per sphere share](proxy_share_cmu.png)", "",
            f"Regenerate: `{command}`.", ""]
    return "\n".join(out)
