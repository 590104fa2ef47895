"""Compression of the per-vertex coefficients: float16, 8-bit, static-vertex pruning, trimming.

The per-cluster arrays (centres, PCA bases, scales, standardization) stay float32 in every
format; only ``coef_`` [K,V,D+1] -- nearly all of the bytes -- is quantized.

Stored layout (:class:`QuantizedCoef`): the coefficients of the ``Vd`` non-static vertices,
vertex-major ``data[Vd,K,D+1]`` (that order is the shader's texel order), and one number per
static vertex (constant model: all slopes zero, the same bias in every cluster).

Per-coefficient error bound ``delta`` (:func:`coef_error_bound`), with ``c'`` the stored value:

- ``f32``: exact, ``delta = 0``.
- ``f16``: round to nearest, ``|c - c'| <= spacing_f16(c') / 2`` (``<= 2^-11 |c'|`` for
  normal numbers, ``2^-25`` below ``2^-14``).
- ``u8``: ``c' = offset + q * scale`` with ``q`` in 0..255 and the range covered, so
  ``|c - c'| <= scale / 2``. ``scheme="column"``: one (scale, offset) per coefficient column
  (cluster k, coefficient j) of each region r, float32, rows ``r K + k`` of [R K, D+1], on a
  grid that holds 0 exactly (zero slopes stay zero). Per region because a region's cluster k
  has nothing to do with another's, and their slopes differ by orders of magnitude (MakeHuman
  RegionalAO (5,5), ``aomitsuba fit data/mh_train128.zarr --method regional``: largest |slope|
  0.78 in one region, 8391 in a hand's; on ``data/mh_test4096.zarr`` one shared column range
  per (k, j) raised the mean abs error by 0.0123, per-region columns by 0.0003);
  ``scheme="vertex_cluster"``: one float16 (scale, offset) per vertex and cluster.
  Static vertices' values: one float32 (scale, offset) for all of them.

AO bound (:func:`ao_error_bound`): blend weights are non-negative and sum to 1 and the final
clamp is 1-Lipschitz, so per frame and vertex
``|AO' - AO| <= sum_i w_i (delta[k_i,v,0] + sum_j delta[k_i,v,j+1] |y_ij|)``
with the blending (``k_i``, ``w_i``, ``y_i``) of the vertex's region (plus float32 rounding
of the evaluation itself, ~1e-7).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import AomitsubaError
from ..model import state as st

FORMATS = ("f32", "f16", "u8")
U8_SCHEMES = ("column", "vertex_cluster")
#: the measured better 8-bit scheme (reports/export.md): per-column parameters cost almost
#: nothing, per vertex-cluster ones cost 4 bytes per (vertex, cluster) for no accuracy gain
DEFAULT_U8_SCHEME = "column"
_DTYPE = {"f32": np.float32, "f16": np.float16, "u8": np.uint8}


@dataclass(frozen=True, eq=False)
class QuantizedCoef:
    """Quantized ``coef_`` of one model.

    Attributes:
        format: "f32", "f16" or "u8".
        scheme: u8 parameter layout ("column" or "vertex_cluster"), "" otherwise.
        static_mask: [V] bool, vertices stored as one number.
        static_values: [Vs] stored dtype, their values (bias).
        data: [Vd,K,D+1] stored dtype, the other vertices' coefficients.
        scale, offset: u8 only: [R*K,D+1] float32 (column; row r*K+k: region r's cluster k)
            or [Vd,K] float16 (vertex_cluster).
        static_scale, static_offset: u8 only: [] float32, for ``static_values``.
        region: [V] the vertex's region when the column parameters are per region (u8
            column, R > 1), else None.
    """

    format: str
    scheme: str
    static_mask: np.ndarray
    static_values: np.ndarray
    data: np.ndarray
    scale: np.ndarray | None = None
    offset: np.ndarray | None = None
    static_scale: np.ndarray | None = None
    static_offset: np.ndarray | None = None
    region: np.ndarray | None = None

    @property
    def shape(self) -> tuple[int, int, int]:
        """(K, V, D+1) of the coefficients it stands for."""
        return self.data.shape[1], len(self.static_mask), self.data.shape[2]

    def arrays(self) -> dict[str, np.ndarray]:
        """The stored arrays (the static mask bit-packed), as written to files."""
        out = {"static_bits": np.packbits(self.static_mask), "static_values": self.static_values,
               "data": self.data}
        for n in ("scale", "offset", "static_scale", "static_offset"):
            if getattr(self, n) is not None:
                out[n] = getattr(self, n)
        return out

    @property
    def nbytes(self) -> int:
        return sum(a.nbytes for a in self.arrays().values())

    @property
    def column_regions(self) -> int:
        """R of the u8 column parameters (1: shared by every vertex)."""
        return len(self.scale) // self.shape[0] if self.region is not None else 1

    def column_params(self) -> tuple[np.ndarray, np.ndarray]:
        """u8 column scheme: (scale, offset) of every stored coefficient, broadcastable to
        ``data`` [Vd,K,D+1]."""
        if self.region is None:
            return self.scale, self.offset
        K, _, D1 = self.shape
        r = np.asarray(self.region)[~self.static_mask]
        R = self.column_regions
        return self.scale.reshape(R, K, D1)[r], self.offset.reshape(R, K, D1)[r]


def constant_vertices(coef: np.ndarray) -> np.ndarray:
    """[V] bool: vertices whose model is a constant (zero slopes, one bias in every cluster).

    Args:
        coef: [K,V,D+1].
    """
    return np.all(coef[:, :, 1:] == 0, axis=(0, 2)) & np.all(coef[:, :, 0] == coef[:1, :, 0], axis=0)


def _u8_grid(lo: np.ndarray, hi: np.ndarray, zero_exact: bool):
    """float32 (scale, offset) covering [lo, hi] with 256 levels (0 on the grid if zero_exact)."""
    lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    if zero_exact:
        lo, hi = np.minimum(lo, 0), np.maximum(hi, 0)
    scale = (hi - lo) / 255
    scale = np.where(scale > 0, scale, 1.0).astype(np.float32)
    if zero_exact:  # offset a whole number of steps below 0; covers [lo, hi] to within scale/2
        offset = (-np.round(-lo / scale) * scale).astype(np.float32)
    else:
        offset = lo.astype(np.float32)
    return scale, offset


def _to_u8(c: np.ndarray, scale: np.ndarray, offset: np.ndarray) -> np.ndarray:
    q = np.round((c.astype(np.float64) - offset) / scale)
    return np.clip(q, 0, 255).astype(np.uint8)


def _f16(a: np.ndarray, what: str) -> np.ndarray:
    with np.errstate(over="ignore"):
        h = a.astype(np.float16)
    if not np.all(np.isfinite(h)):
        raise AomitsubaError(f"{what} exceed the float16 range (|c| > 65504); export as f32")
    return h


def quantize(coef: np.ndarray, static_mask: np.ndarray | None, format: str,
             scheme: str = DEFAULT_U8_SCHEME, prune: bool = True,
             region: np.ndarray | None = None) -> QuantizedCoef:
    """Compress coefficients.

    Args:
        coef: [K,V,D+1] float32, ``ao_k(v) = coef[k,v,0] + coef[k,v,1:] . y_k``.
        static_mask: [V] bool, the model's static vertices (only those that really are
            constant are pruned), or None.
        format: "f32", "f16" or "u8".
        scheme: u8 parameter layout, see the module docstring.
        prune: store static vertices as one number each.
        region: [V] the vertex's region (a RegionalAO's ``region_``; None: one region):
            u8 column parameters are per region.
    """
    if format not in FORMATS:
        raise AomitsubaError(f"unknown quantization {format!r} (choose from {', '.join(FORMATS)})")
    if format == "u8" and scheme not in U8_SCHEMES:
        raise AomitsubaError(f"unknown 8-bit scheme {scheme!r} (choose from {', '.join(U8_SCHEMES)})")
    coef = np.asarray(coef, np.float32)
    K, V, D1 = coef.shape
    static = np.zeros(V, bool)
    if prune and static_mask is not None:
        static = np.asarray(static_mask, bool) & constant_vertices(coef)
    values = coef[0, static, 0]
    dyn = np.ascontiguousarray(coef[:, ~static].transpose(1, 0, 2))  # [Vd,K,D+1]
    if format == "f32":
        return QuantizedCoef("f32", "", static, values.copy(), dyn)
    if format == "f16":
        return QuantizedCoef("f16", "", static, _f16(values, "static values"), _f16(dyn, "coefficients"))
    if len(values):
        s_scale, s_offset = _u8_grid(values.min(), values.max(), zero_exact=False)
    else:
        s_scale, s_offset = np.float32(1), np.float32(0)
    s_q = _to_u8(values, s_scale, s_offset)
    if scheme == "column":
        if region is not None and np.max(region, initial=0) == 0:
            region = None  # one region: the shared columns
        r = np.zeros(len(dyn), np.int64) if region is None else np.asarray(region)[~static]
        R = 1 if region is None else int(np.max(region)) + 1
        lo = np.stack([dyn[r == i].min(axis=0, initial=0) for i in range(R)])  # [R,K,D+1]
        hi = np.stack([dyn[r == i].max(axis=0, initial=0) for i in range(R)])
        scale, offset = _u8_grid(lo, hi, zero_exact=True)
        q = _to_u8(dyn, scale[r], offset[r])
        scale, offset = scale.reshape(R * K, D1), offset.reshape(R * K, D1)
        return QuantizedCoef("u8", scheme, static, s_q, q, scale, offset, np.asarray(s_scale, np.float32),
                             np.asarray(s_offset, np.float32), None if region is None else np.asarray(region))
    else:  # float16 parameters, rounded outwards so the range stays covered
        lo, hi = dyn.min(axis=2), dyn.max(axis=2)
        offset = _f16(lo, "coefficients")
        offset = np.where(offset.astype(np.float64) > lo, np.nextafter(offset, np.float16(-np.inf)), offset)
        scale = _f16(np.maximum((hi - offset.astype(np.float64)) / 255, 2.0 ** -24), "coefficient ranges")
        short = offset.astype(np.float64) + 255 * scale.astype(np.float64) < hi
        scale = np.where(short, np.nextafter(scale, np.float16(np.inf)), scale)
        q = _to_u8(dyn, scale[..., None].astype(np.float64), offset[..., None].astype(np.float64))
    return QuantizedCoef("u8", scheme, static, s_q, q, scale, offset,
                         np.asarray(s_scale, np.float32), np.asarray(s_offset, np.float32))


def dequantized_parts(q: QuantizedCoef) -> tuple[np.ndarray, np.ndarray]:
    """(static values [Vs] f32, dynamic coefficients [Vd,K,D+1] f32) as the shader computes them."""
    if q.format != "u8":
        return q.static_values.astype(np.float32), q.data.astype(np.float32)
    values = q.static_values.astype(np.float32) * q.static_scale + q.static_offset
    if q.scheme == "column":
        scale, offset = q.column_params()
        dyn = q.data.astype(np.float32) * scale + offset
    else:
        dyn = q.data.astype(np.float32) * q.scale[..., None].astype(np.float32) \
            + q.offset[..., None].astype(np.float32)
    return values.astype(np.float32), dyn.astype(np.float32)


def dequantize(q: QuantizedCoef) -> np.ndarray:
    """The coefficients [K,V,D+1] float32 that ``q`` stands for."""
    K, V, D1 = q.shape
    values, dyn = dequantized_parts(q)
    coef = np.zeros((K, V, D1), np.float32)
    coef[:, ~q.static_mask] = dyn.transpose(1, 0, 2)
    coef[:, q.static_mask, 0] = values
    return coef


def coef_error_bound(q: QuantizedCoef) -> np.ndarray:
    """Per-coefficient bound [K,V,D+1] on ``|original - dequantized|`` (module docstring)."""
    K, V, D1 = q.shape
    if q.format == "f32":
        return np.zeros((K, V, D1), np.float32)
    if q.format == "f16":
        s_delta = np.spacing(np.abs(q.static_values)).astype(np.float32) / 2
        d_delta = np.spacing(np.abs(q.data)).astype(np.float32) / 2
    else:
        s_delta = np.full(len(q.static_values), q.static_scale / 2, np.float32)
        scale = (q.column_params()[0] if q.scheme == "column" else q.scale[..., None]).astype(np.float32)
        d_delta = np.broadcast_to(scale / 2, q.data.shape)
    delta = np.zeros((K, V, D1), np.float32)
    delta[:, ~q.static_mask] = np.asarray(d_delta).transpose(1, 0, 2)
    delta[:, q.static_mask, 0] = s_delta
    return delta


def ao_error_bound(delta: np.ndarray, idx: np.ndarray, w: np.ndarray, y: np.ndarray,
                   region: np.ndarray | None = None, chunk: int = 64) -> np.ndarray:
    """Bound [F,V] on the AO change caused by coefficient errors ``delta``.

    Args:
        delta: [K,V,D+1] per-coefficient bound (:func:`coef_error_bound`).
        idx, w, y: the blending of F frames per region, [F,R,m], [F,R,m], [F,R,m,D]
            (:func:`aomitsuba.model.state.blend_weights`), or of one region, [F,m],
            [F,m], [F,m,D] (:func:`aomitsuba.model.blend_weights`) when ``region`` is None.
        region: [V] the vertex's region (None: one region).
    """
    if region is None:
        idx, w, y = idx[:, None], w[:, None], y[:, None]
        region = np.zeros(delta.shape[1], np.int32)
    F, R, m = idx.shape
    out = np.zeros((F, delta.shape[1]), np.float64)
    ay = np.abs(np.asarray(y, np.float64))
    for r in range(R):
        cols = np.flatnonzero(region == r)
        dr = delta[:, cols]
        for s in range(0, F, chunk):
            f = slice(s, s + chunk)
            acc = np.zeros((len(idx[f]), len(cols)))
            for i in range(m):
                d = dr[idx[f, r, i]]  # [f,Vr,D+1]
                term = d[:, :, 0] + np.einsum("fvd,fd->fv", d[:, :, 1:], ay[f, r, i])
                acc += w[f, r, i, None] * term
            out[f, cols] = acc
    return out.astype(np.float32)


def quantized_model(model, q: QuantizedCoef):
    """``model`` with its coefficients replaced by the dequantized ``q``."""
    return st.with_state(model, coef_=dequantize(q))


# ----- trimming to a size budget -----

def drop_last_dim(model):
    """The model without each cluster's weakest reduced dimension (the last: components are
    ordered by variance or by AO predicted), in every region. A truncation, not a refit: the
    remaining slopes are kept."""
    s = st.model_state(model)
    D = st.dims(s)["D"]
    if D <= 1:
        raise AomitsubaError("cannot drop a dimension: the model has one")
    return st.with_state(model, coef_=np.ascontiguousarray(s["coef_"][:, :, :D]),
                         pca_components_=np.ascontiguousarray(s["pca_components_"][:, :, :D - 1]),
                         n_dims_=np.minimum(s["n_dims_"], D - 1).astype(np.int32),
                         y_lo_=np.ascontiguousarray(s["y_lo_"][:, :, :D - 1]),
                         y_hi_=np.ascontiguousarray(s["y_hi_"][:, :, :D - 1]))


#: the state arrays with one row per cluster ([R,K,...]; coef_ is [K,V,D+1])
_PER_CLUSTER = ("centers_", "cluster_scale_", "pca_mean_", "pca_components_", "n_dims_", "ridge_",
                "y_lo_", "y_hi_")


def drop_redundant_cluster(model):
    """The model without, in each region, the cluster whose centre lies nearest another
    centre (the most redundant one); the others keep their local models and blend over the
    gap. A vertex loses its region's dropped cluster."""
    s = st.model_state(model)
    R, K = s["cluster_scale_"].shape
    if K <= 1:
        raise AomitsubaError("cannot drop a cluster: the model has one")
    keep = np.ones((R, K), bool)
    for r in range(R):
        c = s["centers_"][r].astype(np.float64)
        d = np.linalg.norm(c[:, None] - c[None], axis=-1) / s["cluster_scale_"][r].astype(np.float64)[:, None]
        np.fill_diagonal(d, np.inf)
        keep[r, int(np.argmin(d.min(axis=1)))] = False
    out = {n: np.ascontiguousarray(s[n][keep].reshape(R, K - 1, *s[n].shape[2:])) for n in _PER_CLUSTER}
    coef = s["coef_"].transpose(1, 0, 2)  # [V,K,D+1]
    V, _, D1 = coef.shape
    out["coef_"] = np.ascontiguousarray(coef[keep[s["region_"]]].reshape(V, K - 1, D1).transpose(1, 0, 2))
    return st.with_state(model, **out)


def trim_to_budget(model, max_bytes: int, size_of) -> tuple[object, list[str]]:
    """Shrink ``model`` until ``size_of(model) <= max_bytes``.

    Each step shrinks the larger of K and D+1 (dimensions first on a tie) so the model stays
    balanced: :func:`drop_last_dim` or :func:`drop_redundant_cluster` (in every region of a
    RegionalAO at once: K and D are shared by its regions).

    Returns:
        (the trimmed model, the steps taken as text).
    """
    steps = []
    while size_of(model) > max_bytes:
        K, _, D1 = np.shape(model.coef_)
        if K == 1 and D1 <= 2:
            raise AomitsubaError(f"cannot fit the model in {max_bytes} bytes "
                                 f"(1 cluster x 1 dim takes {size_of(model)})")
        if D1 > 2 and (D1 >= K or K == 1):
            model = drop_last_dim(model)
            steps.append(f"dims {D1 - 1} -> {D1 - 2}")
        else:
            model = drop_redundant_cluster(model)
            steps.append(f"clusters {K} -> {K - 1}")
    return model, steps
