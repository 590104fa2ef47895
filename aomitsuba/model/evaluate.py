"""Evaluating a fitted model: a Dr.Jit fast path and a numpy reference (agree to 1e-5).

Both take the per-frame blending state from :func:`~aomitsuba.model.clustered.blend_weights`
(idx [F,m], w [F,m], y [F,m,D]; cost O(K P D) per frame) and then compute, per frame f and
vertex v,

    AO[f,v] = clamp(sum_j w[f,j] (coef_[idx[f,j],v,0] + coef_[idx[f,j],v,1:] . y[f,j]), 0, 1)

so the cost per frame is O(m V D): it does not depend on the number of training frames.
"""

from __future__ import annotations

import numpy as np

from ..errors import AomitsubaError
from .clustered import blend_weights

_DRJIT_LANES = 1 << 24  # frames x vertices per Dr.Jit launch (64 MiB of float32 output)


def predict(model, features, backend: str = "numpy") -> np.ndarray:
    """AO [F,V] float32 in [0,1] for features [F,P]; backend "numpy" or "drjit"."""
    if backend == "numpy":
        return predict_numpy(model, features)
    if backend == "drjit":
        return predict_drjit(model, features)
    raise AomitsubaError(f"unknown evaluation backend {backend!r} (numpy or drjit)")


def predict_numpy(model, features) -> np.ndarray:
    """Reference: scatter the m weights into a dense [F,K,D+1] design, one matmul with coef_."""
    idx, w, y = blend_weights(model, features)
    f, m = idx.shape
    k, v, d1 = model.coef_.shape
    design = np.zeros((f, k, d1), np.float32)
    rows = np.arange(f)[:, None]
    design[rows, idx, 0] = w
    design[rows, idx, 1:] = w[:, :, None] * y
    coef = model.coef_.transpose(0, 2, 1).reshape(k * d1, v)
    out = design.reshape(f, k * d1) @ coef
    return np.clip(out, 0.0, 1.0, out=out)


def predict_drjit(model, features) -> np.ndarray:
    """Dr.Jit (LLVM) evaluation: one lane per (frame, vertex); gathers the coefficients of
    the frame's m active clusters and takes the weighted dot product with [1, y]."""
    import drjit as dr
    from drjit.llvm import Float, UInt32

    idx, w, y = blend_weights(model, features)
    f, m = idx.shape
    k, v, d1 = model.coef_.shape
    coef = Float(np.ascontiguousarray(model.coef_).ravel())
    out = np.empty((f, v), np.float32)
    step = max(1, _DRJIT_LANES // v)
    for s in range(0, f, step):
        fc = min(step, f - s)
        idx_c = UInt32(np.ascontiguousarray(idx[s:s + fc]).ravel().astype(np.uint32))
        w_c = Float(np.ascontiguousarray(w[s:s + fc]).ravel())
        y_c = Float(np.ascontiguousarray(y[s:s + fc]).ravel()) if d1 > 1 else None
        lane = dr.arange(UInt32, fc * v)
        frame = lane // v
        vert = lane - frame * v
        acc = dr.zeros(Float, fc * v)
        for j in range(m):
            slot = frame * m + j
            base = (dr.gather(UInt32, idx_c, slot) * v + vert) * d1
            val = dr.gather(Float, coef, base)
            for d in range(d1 - 1):
                val = dr.fma(dr.gather(Float, y_c, slot * (d1 - 1) + d),
                             dr.gather(Float, coef, base + 1 + d), val)
            acc = dr.fma(dr.gather(Float, w_c, slot), val, acc)
        acc = dr.clip(acc, 0.0, 1.0)
        dr.eval(acc)
        out[s:s + fc] = acc.numpy().reshape(fc, v)
    return out


def error_report(pred: np.ndarray, ao: np.ndarray, labels=None) -> dict:
    """Errors of pred [F,V] against ao [F,V]: mean/rms/p99/max abs error and per-class mean."""
    err = np.abs(pred.astype(np.float64) - ao)
    rep = {"mean_abs_error": float(err.mean()), "rmse": float(np.sqrt((err ** 2).mean())),
           "p99_abs_error": float(np.quantile(err, 0.99)), "max_abs_error": float(err.max())}
    if labels is not None:
        labels = np.asarray(labels).astype(str)
        rep["per_class"] = {str(c): float(err[labels == c].mean()) for c in np.unique(labels)}
    return rep


def evaluate_model(model, features, ao, std_error=None, labels=None, spp=None,
                   backend: str = "drjit") -> dict:
    """The ``aomitsuba evaluate`` report of a model on a dataset (see the CLI for the keys).

    ``eval_ms_per_frame`` times one pass over all frames after a short warm-up (which also
    compiles the Dr.Jit kernel), blending weights included.
    """
    import time

    from .io import model_bytes
    predict(model, features[: min(len(features), 8)], backend=backend)
    t0 = time.perf_counter()
    pred = predict(model, features, backend=backend)
    elapsed = time.perf_counter() - t0
    rep = error_report(pred, ao, labels)
    noise = None
    if std_error is not None and np.isfinite(std_error).any():
        noise = float(np.nanmean(std_error))
    rep.update({"frames": int(ao.shape[0]), "vertices": int(ao.shape[1]),
                "model_bytes": int(model_bytes(model)), "eval_ms_per_frame": 1e3 * elapsed / len(ao),
                "gt_spp": spp, "gt_noise": noise})
    return rep
