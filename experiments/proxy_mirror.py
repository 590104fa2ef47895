"""Fitting the proxy model on mirror frames too: chosen by inner cross-validation (CMU training
frames only).

Protocol (fixed before its scores; no test frame is read. It was first run as an uncommitted
probe with this protocol and a bone map from the overlap of mirrored skin weights, which paired
some bones wrongly (LHipJoint with RightUpLeg, LeftShoulder with RightArm): mirror frames scored
0.0281 against 0.0285 there. Its second run paired the bones by the reflected rest skeleton;
this module pairs them by the reflected centroids of each bone's skin, the same pairs here):
- Data: ``data/cmu_train128.zarr`` only (the CMU library, every 4th frame, 128 spp), the
  spheres of ``proxy_features`` (each bone's list cut once at the default share, ranked on 32
  evenly spaced training frames).
- Mirror frames: :class:`aomitsuba.model.mirror.Mirror` of the rig (the reflection, the vertex
  and bone maps); each training frame's mirror pose (``Mirror.inputs``) with its AO taken at the
  mirror vertices (``Mirror.ao``), no bake.
- Score: leave one CMU subject out over the training frames: ``ProxyAO``'s least-squares fit (ridge
  1e-5, the occlusion coefficients held <= 0) on four subjects' frames, as baked ("as baked") or
  with their mirror frames too ("with mirror frames"; the held-out subject's mirror frames
  are never in a fit); mean abs error of clamp(prediction, 0, 1) on the fifth subject's frames
  as baked, pooled over the five.
- Choice: the lower pooled inner error; within 1e-4: "as baked" (the simpler).
- Reported: the pooled error, the walking clips, the hands, per subject, per body part; how far
  the mirror poses' posed skin is from the mirror image of the posed skin (``Mirror.error`` on
  the ranking frames).
"""

from __future__ import annotations

import numpy as np

from aomitsuba.model.mirror import Mirror
from aomitsuba.model.proxy import SHARE_FRAMES
from aomitsuba.model.spheres import design, features

from . import protocol_markdown
from .proxy_data import fit_cells
from .proxy_features import CHUNK, TIE, load_training, part_table, row_stats, score_table, scores, skin_design

CANDIDATES = ("as baked", "with mirror frames")


def choose(rows: dict, tie: float = TIE) -> str:
    """"with mirror frames" when its inner error is lower than "as baked"'s by more than ``tie``."""
    a, b = (rows[c]["inner"] for c in CANDIDATES)
    return CANDIDATES[1] if b < a - tie else CANDIDATES[0]


def run(train_path, log=print) -> dict:
    """The inner scores of both candidates and the choice (JSON-able)."""
    t = load_training(train_path, log)
    rig, x, ao, subjects = t.rig, t.x, t.ao, t.subjects
    mirror = Mirror.of(rig)
    rank = np.unique(np.linspace(0, len(x) - 1, SHARE_FRAMES).astype(int))
    gap = mirror.error(rig, x[rank])
    xm, am = mirror.inputs(x), mirror.ao(ao)
    cells = {}
    for s in np.unique(subjects):
        rows = np.flatnonzero(subjects == s)
        cells[s] = (row_stats(rows, skin_design(rig, x), ao), row_stats(rows, skin_design(rig, xm), am))
    log("normal equations done")
    err = {c: np.zeros(ao.shape, np.float32) for c in CANDIDATES}
    for s in cells:
        rows = np.flatnonzero(subjects == s)
        baked = [cells[k][0] for k in cells if k != s]
        coefs = {CANDIDATES[0]: fit_cells(baked), CANDIDATES[1]: fit_cells(baked + [cells[k][1] for k in cells if k != s])}
        for i in range(0, len(rows), CHUNK):
            r = rows[i:i + CHUNK]
            d = design(features(rig, x[r]))
            for c, coef in coefs.items():
                err[c][r] = np.abs(np.clip(np.einsum("fvi,vi->fv", d, coef), 0.0, 1.0) - ao[r])
        log(f"subject {s}: " + ", ".join(f"{c} {err[c][rows].mean():.5f}" for c in CANDIDATES))
    rows = {c: scores(e, subjects, t.walk, t.regions, t.hands) for c, e in err.items()}
    return {"train": {"path": str(train_path), "frames": int(len(ao)), "spp": t.meta.get("spp")},
            "vertices": int(ao.shape[1]), "spheres": int(len(rig.sphere_bone)),
            "mirror": {"axis": int(mirror.axis), "posed_gap": gap,
                       "bone_pairs": int((mirror.bone != np.arange(len(mirror.bone))).sum() // 2)},
            "tie": TIE, "rows": rows, "chosen": choose(rows)}


def markdown(res: dict, command: str) -> str:
    """The report page of :func:`run`'s result."""
    rows, chosen = res["rows"], res["chosen"]
    m = res["mirror"]
    out = ["# Proxy model: fitting on mirror frames too, chosen by inner cross-validation (CMU training frames only)", "",
           f"Train {res['train']['frames']} frames ({res['train']['spp']} spp), {res['vertices']} vertices, "
           f"{res['spheres']} spheres. Mirror: axis {'xyz'[m['axis']]}, {m['bone_pairs']} bone pairs; the mirror poses' "
           f"posed skin lies {m['posed_gap']:.1e} of the character's size (mean) from the mirror image of the posed skin.",
           "", "## Protocol", "", protocol_markdown(__doc__), "",
           "## Inner scores (leave one subject out, training frames)", "", *score_table(rows, chosen),
           "", f"**Chosen: {chosen}.**", "", "## Per body part (inner error)", "", *part_table(rows)]
    out += ["", "These are inner (training-frame) scores at 128 spp: they choose; they are not held-out figures.", "",
            f"Regenerate: `{command}`.", ""]
    return "\n".join(out)
