"""Recombined poses as extra training frames: the upper body of one frame on the lower body of
another of the same actor. Inner cross-validation on CMU training frames only.

The held-out error falls with every actor added (``reports/proxy_data_cmu``), and the mirror
frames, a free second "actor", helped. Recombination makes new poses from an actor's own frames:
arms and trunk of one frame over the hips and legs of another, so hands, arms and legs meet in
configurations the clips never show together. Unlike the mirror it needs a bake.

Protocol (fixed before any score was seen; no test frame is read):
- Data: ``data/cmu_train128.zarr`` (the CMU library, every 4th frame, 128 spp) and its
  recombined twin ``data/cmu_mix_train128.zarr``: :func:`recombine` of the same 2,454 frames
  (each frame keeps its root, hip and leg rotations and its root translation and takes every
  rotation from ``LowerBack`` up, :data:`UPPER`, from a frame drawn uniformly, seed 0, among the
  same subject's training frames; labelled ``mix:s<subject>``), baked the same way (128 spp).
  The spheres of ``proxy_features`` (each bone's list cut once at the default share, ranked on
  32 evenly spaced frames of the real training set).
- Score: leave one CMU subject out over the real training frames: ``ProxyAO``'s least-squares fit
  (ridge 1e-5, the occlusion coefficients held <= 0, every frame's mirror pose too) on the other
  four subjects' real frames ("real") or on those and the same four subjects' recombined frames
  ("real + recombined"; a recombined frame is made from one subject's frames, so it is in that
  subject's fold); mean abs error of clamp(prediction, 0, 1) on the held-out subject's real
  frames, pooled over the five.
- Choice: the lower pooled inner error; within 1e-4: "real" (no extra bake).
- Reported: the pooled error, the walking clips, the hands, per subject, per body part.
"""

from __future__ import annotations

import numpy as np

from aomitsuba.errors import AomitsubaError
from aomitsuba.model.data import load_training_data, skin_inputs_of
from aomitsuba.model.mirror import Mirror
from aomitsuba.model.spheres import design, features
from aomitsuba.motion import Motion
from aomitsuba.motion.cmu import label_subject
from aomitsuba.motion.jointmap import CMU_JOINTS, CMU_PARENTS

from . import protocol_markdown
from .proxy_data import fit_cells
from .proxy_features import CHUNK, TIE, load_training, part_table, row_stats, score_table, scores, skin_design

CANDIDATES = ("real", "real + recombined")
NAME = "recombined"
SPLIT = "LowerBack"


def _subtree(root: str) -> tuple[str, ...]:
    inside = {CMU_JOINTS.index(root)}
    for j, p in enumerate(CMU_PARENTS):      # parents precede children
        if p in inside:
            inside.add(j)
    return tuple(CMU_JOINTS[j] for j in sorted(inside))


#: the joints whose rotations a recombined frame takes from its partner frame
UPPER = _subtree(SPLIT)


def recombine(motion: Motion, seed: int = 0) -> Motion:
    """``motion`` (canonical, every label naming a CMU subject) with each frame's :data:`UPPER`
    rotations taken from a frame drawn uniformly among the frames of the same subject;
    labels ``mix:s<subject>``, one sequence per subject, frame_index the frame's own."""
    if motion.native:
        raise AomitsubaError(f"motion {motion.source!r}: recombination needs a canonical (CMU) motion")
    subj = np.array([label_subject(c) for c in motion.labels], dtype=object)
    if any(s is None for s in subj):
        raise AomitsubaError(f"motion {motion.source!r}: every label must name a CMU subject to recombine")
    subj = subj.astype(int)
    rng = np.random.default_rng(seed)
    partner = np.arange(motion.n_frames)
    for s in np.unique(subj):
        idx = np.flatnonzero(subj == s)
        partner[idx] = rng.choice(idx, len(idx))
    cols = [motion.joints.index(j) for j in UPPER if j in motion.joints]
    rot = motion.rotations.copy()
    rot[:, cols] = motion.rotations[partner][:, cols]
    return Motion(motion.joints, rot, motion.root_translation, motion.fps,
                  np.array([f"mix:s{s}" for s in subj]), subj.astype(np.int32), motion.frame_index,
                  f"recombined (seed {seed}) {motion.source}", motion.leg_length, motion.rest_directions)


def run(train_path, mix_path, log=print, name: str = NAME) -> dict:
    """Both candidates' inner scores and the choice (JSON-able): the fits on the real frames and
    on those and the frames of ``mix_path``, whose frames labelled with a subject join that
    subject's fold and the others every fold (``name``: the second candidate's "real + name")."""
    t = load_training(train_path, log)
    rig, x, ao, subjects = t.rig, t.x, t.ao, t.subjects
    _, mao, _, mlabels, _, mmeta = load_training_data(mix_path)
    mx, _ = skin_inputs_of(mix_path, mmeta)
    msub = np.array([label_subject(c) or 0 for c in mlabels])       # 0: no subject, every fold
    if mao.shape[1] != ao.shape[1] or set(msub.tolist()) - set(subjects.tolist()) - {0}:
        raise AomitsubaError(f"{mix_path}: its vertices or subjects are not those of {train_path}")
    names = (CANDIDATES[0], f"real + {name}")
    mirror = Mirror.of(rig)
    sets = [(x, ao, subjects), (mx, mao, msub)]
    sets = [(skin_design(rig, xi), ai, si, skin_design(rig, mirror.inputs(xi)), mirror.ao(ai)) for xi, ai, si in sets]
    cells = {s: [[row_stats(rows, d, a), row_stats(rows, dm, am)] for d, a, sub, dm, am in sets
                 for rows in [np.flatnonzero(sub == s)]] for s in np.unique(np.r_[subjects, msub])}
    log("normal equations done")
    err = {c: np.zeros(ao.shape, np.float32) for c in names}
    for s in np.unique(subjects):
        real = [c for k in cells if k != s for c in cells[k][0]]
        mixed = [c for k in cells if k != s for c in cells[k][1]]
        coefs = {names[0]: fit_cells(real), names[1]: fit_cells(real + mixed)}
        rows = np.flatnonzero(subjects == s)
        for i in range(0, len(rows), CHUNK):
            r = rows[i:i + CHUNK]
            d = design(features(rig, x[r]))
            for c, coef in coefs.items():
                err[c][r] = np.abs(np.clip(np.einsum("fvi,vi->fv", d, coef), 0.0, 1.0) - ao[r])
        log(f"subject {s}: " + ", ".join(f"{c} {err[c][rows].mean():.5f}" for c in names))
    res = {c: scores(e, subjects, t.walk, t.regions, t.hands) for c, e in err.items()}
    a, b = (res[c]["inner"] for c in names)
    return {"train": {"path": str(train_path), "frames": int(len(ao)), "spp": t.meta.get("spp")},
            "mix": {"path": str(mix_path), "frames": int(len(mao)), "spp": mmeta.get("spp")},
            "vertices": int(ao.shape[1]), "upper": list(UPPER), "tie": TIE, "rows": res,
            "chosen": names[1] if b < a - TIE else names[0]}


def markdown(res: dict, command: str, title: str = "recombined poses", doc: str = __doc__, name: str = NAME,
             note: str | None = None) -> str:
    """The report page of :func:`run`'s result (``title``, the protocol ``doc``, the extra
    frames' ``name``, ``note`` after the data line: by default the recombined upper body)."""
    rows, chosen = res["rows"], res["chosen"]
    note = f"; the upper body: {', '.join(res['upper'])}" if note is None else note
    out = [f"# Proxy model: {title} as extra training frames, by inner cross-validation (CMU training frames only)", "",
           f"Train {res['train']['frames']} frames ({res['train']['spp']} spp) and {res['mix']['frames']} {name} "
           f"frames ({res['mix']['spp']} spp), {res['vertices']} vertices{note}.",
           "", "## Protocol", "", protocol_markdown(doc), "",
           "## Inner scores (leave one subject out, real training frames)", "", *score_table(rows, chosen),
           "", f"**Chosen: {chosen}.**", "", "## Per body part (inner error)", "", *part_table(rows)]
    out += ["", "These are inner (training-frame) scores at 128 spp: they choose; they are not held-out figures.", "",
            f"Regenerate: `{command}`.", ""]
    return "\n".join(out)
