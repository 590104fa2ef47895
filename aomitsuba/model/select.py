"""Model selection: the smallest clustered model that meets an error budget.

Candidates (clusters x dims) are tried in order of model size (:func:`~aomitsuba.model.io.
state_bytes`, with the static vertices of the full data); each is scored by cross-validation
with folds made of whole sequences (neighbouring frames are nearly equal, so random-frame
folds would leak). Given the frames' class labels the folds are ``StratifiedGroupKFold``:
each fold holds out sequences of every class it can and keeps the class's other sequences
in training, so the CV error estimates the error on new sequences of known motion classes
(as a hold-out split by sequence does), not extrapolation to a class never seen (which a
fold holding out all of a class's sequences would measure). Without labels: ``GroupKFold``.
Each fold's fit gets its training frames' sequence ids as ``groups``, so the ridge lambdas
are cross-validated inside the fold (nested; the held-out sequences never choose them).
The first candidate whose mean abs error
over the held-out frames is <= ``max_error`` is the smallest that meets the budget; it is
refitted on all frames (with ``groups``). The table lists every candidate tried.

Given ``proxy=(rig, inputs)`` (a :class:`~aomitsuba.model.spheres.ProxyRig` and the frames'
skin inputs [F,12J]), the proxy-sphere model :class:`~aomitsuba.model.proxy.ProxyAO` joins
the candidates at its own size (it is scored on the same folds, with its own inputs).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np
from sklearn.model_selection import GroupKFold, StratifiedGroupKFold

from ..errors import AomitsubaError
from .clustered import ClusteredAO
from .data import weighted_mean_std
from .proxy import ProxyAO, proxy_bytes
from .regional import RegionalAO
from .state import state_bytes


@dataclass
class Selection:
    """Result of :func:`select_model`: ``model`` (None if nothing met the budget), the
    chosen table row and the table searched (dicts: clusters, dims, bytes, cv_mean_abs_error,
    status)."""

    model: ClusteredAO | None
    best: dict | None
    table: list[dict] = field(default_factory=list)


def select_model(features, ao, sequence, max_error: float, max_bytes: int | None = None,
                 clusters=(2, 5, 10, 15), dims=(2, 5, 10, 15), n_folds: int = 3,
                 sample_weight=None, labels=None, regions=None, proxy=None, **params) -> Selection:
    """Cross-validated search over clusters x dims (see the module docstring).

    Args:
        features: [F,P]; ao: [F,V]; sequence: [F] sequence id per frame (the CV groups).
        max_error: budget on the cross-validated mean abs error.
        max_bytes: optional budget on :func:`~aomitsuba.model.io.model_bytes`.
        labels: optional [F] class label per frame: folds stratified by class (see above).
        regions: optional [V] body region per vertex: search the regional family
            (:class:`~aomitsuba.model.RegionalAO` with these regions) instead of the single
            clustering; candidates are still tried in order of the single clustering's size.
        proxy: optional (rig, skin inputs [F,12J]): ProxyAO is a candidate too (see above).
        params: further ClusteredAO / RegionalAO parameters (n_blend, ridge, random_state, ...).
    """
    x = np.asarray(features, np.float32)
    a = np.asarray(ao, np.float32)
    groups = np.asarray(sequence)
    if groups.shape != (len(x),) or len(a) != len(x):
        raise AomitsubaError(f"select_model: features {x.shape}, ao {a.shape} and sequence "
                             f"{groups.shape} disagree in frames")
    n_groups = len(np.unique(groups))
    if n_groups < 2:
        raise AomitsubaError("cross-validation by sequence needs at least 2 sequences, got "
                             f"{n_groups}")
    if not max_error > 0:
        raise AomitsubaError(f"max_error must be > 0, got {max_error!r}")
    w = np.ones(len(x)) if sample_weight is None else np.asarray(sample_weight, np.float64)
    tol = params.get("static_tol", ClusteredAO().static_tol)
    n_static = int((weighted_mean_std(a, w)[1] < tol).sum())
    p, v = x.shape[1], a.shape[1]
    cands = [(state_bytes(k, d, p, v, n_static), k, d) for k in clusters for d in dims]
    if proxy is not None:
        rig, px = proxy[0], np.asarray(proxy[1], np.float32)
        if len(px) != len(x):
            raise AomitsubaError(f"select_model: {len(px)} skin inputs for {len(x)} frames")
        cands.append((proxy_bytes(ProxyAO(rig)), None, None))
    cands.sort(key=lambda c: (c[0], c[1] or 0, c[2] or 0))
    folds = cv_folds(groups, labels, n_folds)
    if regions is None:
        def make(k, d):
            return ClusteredAO(n_clusters=k, n_dims=d, **params)
    else:
        def make(k, d):
            return RegionalAO(regions, n_clusters=k, n_dims=d, **params)
    min_train = min(len(tr) for tr, _ in folds)

    table, best = [], None
    def make_any(k, d):
        return ProxyAO(rig) if k is None else make(k, d)

    def inputs(k):
        return px if k is None else x

    for nbytes, k, d in cands:
        row = {"method": "proxy" if k is None else ("regional" if regions is not None else "clustered"),
               "clusters": k, "dims": d, "bytes": nbytes, "cv_mean_abs_error": None}
        table.append(row)
        if max_bytes is not None and nbytes > max_bytes:
            row["status"] = "over max_bytes"
            continue
        if k is not None and k > min_train:
            row["status"] = f"more clusters than the {min_train} frames of a fold"
            continue
        total = 0.0
        for tr, te in folds:
            m = make_any(k, d).fit(inputs(k)[tr], a[tr], w[tr], groups[tr])
            total += float(np.abs(m.predict(inputs(k)[te]).astype(np.float64) - a[te]).sum())
        row["cv_mean_abs_error"] = err = total / a.size
        row["status"] = "meets" if err <= max_error else "over max_error"
        if err <= max_error:
            best = row
            break
    if best is None:
        return Selection(None, None, table)
    model = make_any(best["clusters"], best["dims"]).fit(inputs(best["clusters"]), a, w, groups)
    return Selection(model, best, table)


def cv_folds(sequence, labels=None, n_folds: int = 3) -> list[tuple]:
    """(train rows, test rows) of the sequence folds (see the module docstring).

    Args:
        sequence: [F] sequence ids; labels: optional [F] class labels; n_folds: folds wanted
            (capped by the number of sequences).
    """
    groups = np.asarray(sequence)
    if isinstance(n_folds, bool) or not isinstance(n_folds, (int, np.integer)) or n_folds < 2:
        raise AomitsubaError(f"cross-validation needs at least 2 folds, got {n_folds!r}")
    n = min(n_folds, len(np.unique(groups)))
    if labels is None:
        return list(GroupKFold(n_splits=n).split(groups, groups=groups))
    y = np.asarray(labels).astype(str)
    if y.shape != groups.shape:
        raise AomitsubaError(f"select_model: labels {y.shape} and sequence {groups.shape} disagree")
    with warnings.catch_warnings():
        # "least populated class has fewer members than n_splits": expected with few
        # sequences per class; the folds are still by whole sequence.
        warnings.filterwarnings("ignore", category=UserWarning, message=".*least populated")
        return list(StratifiedGroupKFold(n_splits=n).split(groups, y, groups))
