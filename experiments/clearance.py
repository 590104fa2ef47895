"""Errors with and without the arm-clearance retarget (:mod:`aomitsuba.motion.clearance`).

Protocol (fixed before any score was seen): the held-out-subject protocol of
:mod:`.subject_holdout` unchanged (train every 4th frame of the CMU library at 128 spp, test
every 30th, offset 1, at 4096 spp; leave one subject out, pooled), run twice: on the motion as
retargeted (``scripts/bake_cmu_data.sh``'s datasets) and on the same frames after
``aomitsuba motion clear-arms`` with its defaults (2 deg grid up to 30 deg, searched every 3rd
frame, 0.2 s smoothing; chosen before any bake). Each model is trained and tested within one
version of the motion. Methods: static, global linear, the paper's clustered (5,5), regional
(5,5) and the proxy-sphere model, each as fitted by default (the proxy model's least-squares
fit, ``loss="squared"``, its default until 2026-12-24). Also per version: forearm and hand
vertices inside the torso or a thigh per test frame (the clearance's own criterion), the
inside test's totals (:mod:`.penetration`), and how far the arms were turned on the test frames.
"""

from __future__ import annotations

import numpy as np

from aomitsuba.bake.dataset import Dataset
from aomitsuba.character import load_character
from aomitsuba.model import make_estimator
from aomitsuba.motion.clearance import SIDES, arm_penetration
from aomitsuba.motion.jointmap import CMU_JOINTS
from aomitsuba.motion.retarget import global_deltas
from aomitsuba.motion.rotation import rotation_angle

from . import penetration, protocol_markdown
from .proxy_holdout import LEAST_SQUARES, load_holdout, scores

METHODS = ("static", "global-linear", "clustered(5,5)", "regional(5,5)", "proxy")


def _model(name, regions, rig):
    """The unfitted estimator of a :data:`METHODS` name (``method`` or ``method(k,d)``)."""
    method, _, grid = name.partition("(")
    clusters, dims = (int(v) for v in grid.rstrip(")").split(",")) if grid else (5, 5)
    params = {"loss": LEAST_SQUARES} if method == "proxy" else {}
    return make_estimator(method, clusters, dims, regions=regions, rig=rig, **params)


def holdout(train_path, test_path, log=print) -> dict:
    """Leave-one-subject-out errors of :data:`METHODS` on one (train, test) pair."""
    d = load_holdout(train_path, test_path)
    err = {m: np.zeros(d.ao_test.shape, np.float32) for m in METHODS}
    for s in sorted(set(d.subjects_test)):
        tr, te = d.subjects_train != s, d.subjects_test == s
        for name in METHODS:
            x_fit, x_eval = (d.skin_train, d.skin_test) if name == "proxy" else (d.x_train, d.x_test)
            m = _model(name, d.regions, d.rig).fit(x_fit[tr], d.ao_train[tr], groups=d.groups[tr])
            err[name][te] = np.abs(m.predict(x_eval[te]) - d.ao_test[te])
            log(f"{test_path} subject {s} {name}: {err[name][te].mean():.4f}")
    return {"train": str(train_path), "test": str(test_path), "frames": int(len(d.ao_test)),
            "gt_noise": d.gt_noise, "rows": {m: scores(e, d) for m, e in err.items()}}


def _motion(path):
    ds = Dataset.open(path)
    motions = list(ds.motions())
    return load_character(ds.attrs["character"]), motions


def turned(original_test, cleared_test) -> dict:
    """Degrees each upper arm was turned on the test frames (the same frames in both)."""
    arms = [CMU_JOINTS.index(joint) for joint, _, _ in SIDES.values()]
    ga, gb = (np.concatenate([global_deltas(m) for m in Dataset.open(p).motions()])[:, arms]
              for p in (original_test, cleared_test))
    deg = np.degrees(rotation_angle(gb @ np.swapaxes(ga, -1, -2)))       # [F,2] left, right
    moved = (deg > 1e-3).any(axis=1)
    return {"frames_turned": float(moved.mean()), "mean_deg": float(deg.mean()),
            "mean_deg_where_turned": float(deg[moved].mean()) if moved.any() else 0.0,
            "max_deg": float(deg.max()), "p90_deg": float(np.percentile(deg, 90))}


def run(versions: dict, log=print) -> dict:
    """``versions``: name -> (train path, test path). Every measurement of the module docstring."""
    out = {"versions": {}}
    for name, (train, test) in versions.items():
        ch, motions = _motion(test)
        pen = np.concatenate([arm_penetration(ch, m) for m in motions])
        full = penetration.run(test, log=lambda s: None)
        out["versions"][name] = {
            **holdout(train, test, log),
            "forearm_hand_in_body_per_frame": float(pen.sum(1).mean()),
            "frames_with_forearm_hand_in_body": float((pen.sum(1) > 0).mean()),
            "inside_per_frame": full["inside_per_frame"], "arms_in_body_per_frame": full["arms_in_body_per_frame"]}
        log(f"{name}: {out['versions'][name]['forearm_hand_in_body_per_frame']:.1f} forearm/hand vertices in the body per frame")
    names = list(versions)
    if len(names) == 2:
        out["turned"] = turned(versions[names[0]][1], versions[names[1]][1])
    return out


def markdown(r: dict, command: str) -> str:
    """The report page of :func:`run`'s result."""
    v = r["versions"]
    names = list(v)
    L = ["# Arm clearance: errors with and without keeping the arms out of the body (CMU, held out by subject)", "",
         f"Command: `{command}`", "", "## Protocol", "", protocol_markdown(__doc__).replace("`penetration`", "`reports/penetration_cmu`"), "",
         "## Interpenetration of the test frames", "",
         "| version | test set | forearm/hand vertices in torso or thighs per frame | frames with any | "
         "inside vertices per frame (all parts) | arm vertices in torso or thighs per frame |",
         "|---|---|---:|---:|---:|---:|"]
    for n in names:
        x = v[n]
        L.append(f"| {n} | `{x['test']}` | {x['forearm_hand_in_body_per_frame']:.1f} | "
                 f"{x['frames_with_forearm_hand_in_body']:.0%} | {x['inside_per_frame']:.1f} | {x['arms_in_body_per_frame']:.1f} |")
    if "turned" in r:
        t = r["turned"]
        L += ["", f"Arms turned on {t['frames_turned']:.0%} of the test frames: {t['mean_deg_where_turned']:.1f} deg "
              f"on average where turned (90th percentile over all frames and arms {t['p90_deg']:.1f}, "
              f"max {t['max_deg']:.1f})."]
    L += ["", "## Mean abs AO error, held out by subject (pooled)", "",
          "| method | " + " | ".join(f"{n} | {n}: hands | {n}: walk" for n in names) + " |",
          "|---|" + "---:|" * (3 * len(names))]
    for m in METHODS:
        cells = [f"{v[n]['rows'][m]['mean_abs_error']:.4f} | {v[n]['rows'][m]['hands']:.4f} | "
                 f"{v[n]['rows'][m]['walk']:.4f}" for n in names]
        L.append(f"| {m} | " + " | ".join(cells) + " |")
    L += ["", "GT noise (mean abs, from the test sets' standard errors): " +
          ", ".join(f"{n} {v[n]['gt_noise']:.4f}" for n in names) + ".", "",
          "Per subject (fold), proxy model: " + "; ".join(
              f"{n}: " + ", ".join(f"s{s} {e:.4f}" for s, e in v[n]["rows"]["proxy"]["per_subject"].items())
              for n in names) + "."]
    return "\n".join(L) + "\n"
