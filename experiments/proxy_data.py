"""What more training data buys the proxy model on real motion: more subjects, more frames, a
second source.

Protocol (fixed before any score was seen; it chooses nothing): the data and folds of
:mod:`.proxy_holdout` (train every 4th frame of the CMU library at 128 spp, test every 30th,
offset 1, at 4096 spp; leave one subject out, scored on the held-out subject's test frames,
pooled over the five folds). The model is ``ProxyAO``'s least-squares fit (``loss="squared"``, its default until 2026-12-24; ridge 1e-5, the occlusion
coefficients held <= 0, every training frame's mirror pose too: ``reports/proxy_mirror_cmu``)
with every sphere (``sphere_share`` 1, so that no sphere ranking depends on the training set:
what ``reports/proxy_bound_cmu`` holds out as well), fitted from per-cell normal equations (one
pass over the frames and their mirrors; equal to ``ProxyAO.fit`` on the same frames). Per
held-out subject s, with O the other four, the training sets:

- *k subjects*, k = 1, 2, 3: every k-subset of O, all their training frames; the error of a
  frame is the mean over the subsets (so each subset counts alike);
- *4 subjects*: all of O (the headline held-out fit);
- *4 subjects, 1/2 or 1/4 of the frames*: every 2nd or 4th training frame of each clip of O
  (every 8th or 16th frame of the motion);
- *4 subjects + DeepMimic*: O and every frame of the DeepMimic set (the second source, 4096
  spp; each frame weighted alike);
- *5 subjects* (for reference: the test subject's own training frames too, other frames of the
  test clips, as ``proxy_bound``'s "subject seen").

Reported per set: the training frames (mean over folds and subsets), the pooled error, the
hands, the walking clips, per subject; the ratio of 4 to 2 subjects (one doubling of the
subjects) and of all to half the frames (one doubling of the frames).

Reading: where doubling the frames of the same subjects buys little and doubling the subjects
buys more, the remaining error is subject diversity (body proportions, style), which a user's
own training set (their character's animations) supplies and this library of five subjects
cannot; the extrapolation of that rate to the targets is an extrapolation, not a measurement.
"""

from __future__ import annotations

from itertools import combinations

import numpy as np

from aomitsuba.errors import AomitsubaError
from aomitsuba.model.data import load_training_data, skin_inputs_of
from aomitsuba.model.mirror import Mirror
from aomitsuba.model.proxy import DEFAULT_RIDGE, monotone_coef
from aomitsuba.model.spheres import design, features

from . import protocol_markdown
from .proxy_features import row_stats, skin_design
from .proxy_holdout import TARGETS, load_holdout, scores

PHASES = 4                   # frame phases within a clip: 1/2 = phases 0, 2; 1/4 = phase 0
MOCAP = "DeepMimic"


def clip_positions(groups: np.ndarray) -> np.ndarray:
    """[F] i64: each frame's index among the frames of its sequence ``groups`` [F] (in order)."""
    g = np.asarray(groups)
    pos = np.zeros(len(g), np.int64)
    for s in np.unique(g):
        idx = np.flatnonzero(g == s)
        pos[idx] = np.arange(len(idx))
    return pos


def fit_cells(cells: list) -> np.ndarray:
    """[V,K] f32 coefficients of ``ProxyAO``'s least-squares fit from the normal equations ``cells``
    [(X^T X [V,K,K], X^T a [V,K], a^T a [V], frames)] summed."""
    xtx, xty, n = sum(c[0] for c in cells), sum(c[1] for c in cells), sum(c[3] for c in cells)
    return monotone_coef(xtx, xty, np.full((len(xty), 1, 1), DEFAULT_RIDGE), float(n)).astype(np.float32)


def _subjects(k: int) -> str:
    return f"{k} subject{'s' * (k != 1)}"


def training_sets(subjects: list, held) -> dict:
    """{set name: [cell keys]} for held-out subject ``held``: a cell key is (subject, phase) of
    the CMU training frames or :data:`MOCAP`; "k subjects" maps to a list of subsets (lists)."""
    others = [s for s in subjects if s != held]
    every = list(range(PHASES))
    out = {}
    for k in range(1, len(others)):
        out[_subjects(k)] = [[(s, p) for s in c for p in every] for c in combinations(others, k)]
    n = len(others)
    out[_subjects(n)] = [[(s, p) for s in others for p in every]]
    out[f"{n} subjects, 1/2 of the frames"] = [[(s, p) for s in others for p in (0, 2)]]
    out[f"{n} subjects, 1/4 of the frames"] = [[(s, 0) for s in others]]
    out[f"{n} subjects + {MOCAP}"] = [[(s, p) for s in others for p in every] + [MOCAP]]
    out[f"{n + 1} subjects (test subject's training frames too)"] = [[(s, p) for s in subjects for p in every]]
    return out


def run(train_path, test_path, mocap_path, log=print) -> dict:
    """The measurements of the module docstring (JSON-able)."""
    d = load_holdout(train_path, test_path)
    _, am, _, _, _, mm = load_training_data(mocap_path)
    xm, _ = skin_inputs_of(mocap_path, mm)
    if am.shape[1] != d.ao_train.shape[1] or xm.shape[1] != d.skin_train.shape[1]:
        raise AomitsubaError(f"{mocap_path}: {am.shape[1]} vertices / {xm.shape[1]} skin inputs, the CMU "
                             f"sets {d.ao_train.shape[1]} / {d.skin_train.shape[1]} (another character)")
    rig = d.rig
    mirror = Mirror.of(rig)

    def both(x, ao):   # rows -> the frames' normal equations plus their mirror frames' (mirrored once)
        plain, flip = (skin_design(rig, x), ao), (skin_design(rig, mirror.inputs(x)), mirror.ao(ao))
        return lambda rows: tuple(u + v for u, v in zip(row_stats(rows, *plain), row_stats(rows, *flip)))
    phase = clip_positions(d.groups) % PHASES
    subjects = sorted(set(d.subjects_train.tolist()))
    cmu = both(d.skin_train, d.ao_train)
    cells = {(s, p): cmu(np.flatnonzero((d.subjects_train == s) & (phase == p)))
             for s in subjects for p in range(PHASES)}
    cells[MOCAP] = both(xm, am)(np.arange(len(am)))
    log("normal equations done")
    test_design = design(features(rig, d.skin_test))                      # [F,V,21] f32 (not f64: 370 MB)
    names = list(training_sets(subjects, subjects[0]))
    err = {k: np.zeros(d.ao_test.shape, np.float32) for k in names}
    frames = {k: [] for k in names}
    for s in sorted(set(d.subjects_test.tolist())):
        te = d.subjects_test == s
        for name, subsets in training_sets(subjects, s).items():
            for keys in subsets:
                coef = fit_cells([cells[c] for c in keys])
                p = np.clip(np.einsum("fvi,vi->fv", test_design[te], coef), 0.0, 1.0)
                err[name][te] += np.abs(p - d.ao_test[te]) / len(subsets)
                frames[name].append(sum(cells[c][3] for c in keys) / 2)     # as baked (the fit sees twice)
        log(f"subject {s}: " + ", ".join(f"{k} {err[k][te].mean():.4f}" for k in names))
    rows = {k: {"frames": float(np.mean(frames[k])), **scores(err[k], d)} for k in names}
    n = len(subjects) - 1
    ratio = {"subjects": rows[_subjects(n)]["mean_abs_error"] / rows[_subjects(n // 2)]["mean_abs_error"],
             "frames": rows[f"{n} subjects"]["mean_abs_error"] / rows[f"{n} subjects, 1/2 of the frames"]["mean_abs_error"]}
    return {"train": str(train_path), "test": str(test_path), "mocap": str(mocap_path),
            "mocap_frames": int(len(am)), "test_frames": int(len(d.ao_test)), "gt_noise": d.gt_noise,
            "spheres": int(len(rig.sphere_bone)), "rows": rows, "doubling_ratio": ratio, "targets": TARGETS}


def markdown(r: dict, command: str) -> str:
    """The report page of :func:`run`'s result."""
    rows = r["rows"]
    subs = list(next(iter(rows.values()))["per_subject"])
    t = r["targets"]
    L = ["# What more training data buys the proxy model on real motion (CMU, held out by subject)", "",
         f"Command: `{command}`  ",
         f"Train `{r['train']}`, test `{r['test']}` ({r['test_frames']} frames, GT noise {r['gt_noise']:.4f}), "
         f"second source `{r['mocap']}` ({r['mocap_frames']} frames); {r['spheres']} spheres, every one per vertex.", "",
         "## Protocol", "", protocol_markdown(__doc__, "Reported per set"), "",
         "## Held-out error by training set", "",
         "| training set | baked frames | error | hands | walking clips | " + " | ".join(f"s{s}" for s in subs) + " |",
         "|---|---:|---:|---:|---:|" + "---:|" * len(subs)]
    for k, x in rows.items():
        L.append(f"| {k} | {x['frames']:.0f} | {x['mean_abs_error']:.4f} | {x['hands']:.4f} | {x['walk']:.4f} | "
                 + " | ".join(f"{x['per_subject'][s]:.4f}" for s in subs) + " |")
    L.append(f"| target (issue 14) | | {t['error']:.3f} | {t['hands']:.3f} | {t['walk']:.3f} |" + " |" * len(subs))
    q = r["doubling_ratio"]
    L += ["", f"One doubling of the subjects (half of them -> all) multiplies the held-out error by **{q['subjects']:.3f}**; "
          f"one doubling of the frames of the same four subjects by **{q['frames']:.3f}**.", "",
          "Reading (written with the protocol, before the scores): "
          + " ".join(__doc__.split("Reading:", 1)[1].split()), ""]
    return "\n".join(L)
