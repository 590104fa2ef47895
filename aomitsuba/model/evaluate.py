"""Evaluating a fitted model: a Dr.Jit fast path and a numpy reference (agree to 1e-5).

Both take the per-frame blending state from :func:`~aomitsuba.model.blending.blend_weights`
(idx [F,m], w [F,m], y [F,m,D]; cost O(K P D) per frame) and then compute, per frame f and
vertex v,

    AO[f,v] = clamp(sum_j w[f,j] (coef_[idx[f,j],v,0] + coef_[idx[f,j],v,1:] . y[f,j]), 0, 1)

so the cost per frame is O(m V D): it does not depend on the number of training frames.
"""

from __future__ import annotations

import time

import numpy as np

from ..errors import AomitsubaError
from .blending import blend_weights

_DRJIT_LANES = 1 << 24  # frames x vertices per Dr.Jit launch (64 MiB of float32 output)
_VERTS_PER_LANE = 8     # vertices per kernel lane (frame-level values gathered once for them)


def predict(model, features, backend: str = "numpy") -> np.ndarray:
    """AO [F,V] float32 in [0,1] for features [F,P] (a ProxyAO: skin inputs [F,12J], see
    :func:`model_inputs`); backend "numpy" or "drjit"."""
    check_backend(backend)
    if hasattr(model, "region_") or hasattr(model, "rig"):   # RegionalAO, ProxyAO: their own
        return model.predict(features, backend=backend)
    if backend == "numpy":
        return predict_numpy(model, features)
    return predict_drjit(model, features)


def seconds_per_frame(model, x, repeats: int = 3) -> float:
    """Dr.Jit evaluation time per frame of ``model`` on inputs ``x`` [F,...]: best of ``repeats``
    after a warm-up call that compiles the kernel (the one timing every report uses)."""
    predict(model, x, backend="drjit")
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        predict(model, x, backend="drjit")
        best = min(best, time.perf_counter() - t0)
    return best / len(x)


def check_backend(backend: str) -> None:
    if backend not in ("numpy", "drjit"):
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
    """Dr.Jit (LLVM) evaluation, one kernel launch per chunk of frames.

    Per frame the CPU computes (:func:`blend_weights`, O(K P D)) the m active clusters'
    coefficient offsets and ``w_j [1, y_j]`` [m,D+1]. A lane of the kernel is one frame and
    ``_VERTS_PER_LANE`` (B) vertices ``u, u + V/B, ...``: it gathers its frame's m (D+2)
    values once and reuses them for its B vertices, whose coefficients (``coef_`` laid out
    [K,D+1,V]: neighbouring lanes read neighbouring addresses) enter B fused dot products.
    Gathers per output: m (D+1) + m (D+2) / B instead of 2 m (D+1) + m. The B outputs are
    separate kernel outputs (no scatter); their [F,V/B] blocks are interleaved on the way
    back. Sizes are literals fixed by the model, so repeated calls reuse the compiled kernel.
    """
    import drjit as dr
    from drjit.llvm import Float, UInt32

    idx, w, y = blend_weights(model, features)
    f, m = idx.shape
    k, v, d1 = model.coef_.shape
    nb = _VERTS_PER_LANE
    vb = -(-v // nb)                                                # vertices per block
    coef_t = np.zeros((k, d1, nb * vb), np.float32)                 # [K,D+1,V padded]
    coef_t[:, :, :v] = model.coef_.transpose(0, 2, 1)
    coef = Float(coef_t.ravel())
    wy = np.concatenate([w[:, :, None], w[:, :, None] * y], axis=2)  # [F,m,D+1]
    base = idx.astype(np.uint32) * np.uint32(d1 * nb * vb)          # [F,m] offsets of the clusters
    out = np.empty((f, nb, vb), np.float32)
    step = max(1, _DRJIT_LANES // (nb * vb))
    for s in range(0, f, step):
        fc = min(step, f - s)
        wy_c = Float(np.ascontiguousarray(wy[s:s + fc]).ravel())
        base_c = UInt32(np.ascontiguousarray(base[s:s + fc]).ravel())
        lane = dr.arange(UInt32, fc * vb)
        frame = lane // vb
        u = lane - frame * vb
        accs = [dr.zeros(Float, fc * vb) for _ in range(nb)]
        for j in range(m):
            slot = frame * m + j
            # weights are sorted (nearest first) and often 0 past the first: skip the loads
            active = True if j == 0 else dr.gather(Float, wy_c, slot * d1) > 0
            b0 = dr.gather(UInt32, base_c, slot, active) + u
            for d in range(d1):
                c = dr.gather(Float, wy_c, slot * d1 + d, active)
                row = b0 + d * nb * vb
                for b in range(nb):
                    accs[b] = dr.fma(c, dr.gather(Float, coef, row + b * vb, active), accs[b])
        accs = [dr.clip(a, 0.0, 1.0) for a in accs]
        dr.eval(*accs)
        for b in range(nb):
            out[s:s + fc, b] = accs[b].numpy().reshape(fc, vb)
    return out.reshape(f, nb * vb)[:, :v]


def mean_abs_error(pred, ref) -> float:
    """Mean |pred - ref| over every element, in float64 (pred and ref broadcast; AO [F,V] or
    [V]): the error every table and threshold of the project reports."""
    return float(np.abs(np.asarray(pred, np.float64) - ref).mean())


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
    predict(model, features[: min(len(features), 8)], backend=backend)
    t0 = time.perf_counter()
    pred = predict(model, features, backend=backend)
    elapsed = time.perf_counter() - t0
    rep = error_report(pred, ao, labels)
    noise = None
    if std_error is not None and np.isfinite(std_error).any():
        noise = float(np.nanmean(std_error))
    rep.update({"frames": int(ao.shape[0]), "vertices": int(ao.shape[1]),
                "model_bytes": int(model.n_bytes()), "eval_ms_per_frame": 1e3 * elapsed / len(ao),
                "gt_spp": spp, "gt_noise": noise})
    return rep
