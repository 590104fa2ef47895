"""ProxyAO: per-vertex AO as a linear function of the analytic occlusion of proxy spheres.

Method (geometry, not pose space; :mod:`.spheres` defines the spheres and their occlusion):
per vertex v and frame, ``x = [1, g_0..g_6, (g_0+..+g_5)^2, h_in, h_near, h_adj, bend_00..bend_22]``
(:func:`~.spheres.design` of the :func:`~.spheres.features`: the grouped sphere occlusion, the
penetration sums, the dominant bone's bend) and

    AO(v) = clamp(coef_[v] . x, 0, 1)            coef_ [V,21] f32

fitted per vertex by ridge least squares (the constant unpenalized; penalty
``lambda * sum of weights`` on the other 20), by default lambda :data:`DEFAULT_RIDGE` and the
coefficients of the 7 group sums and the 3 penetration sums held <= 0 (``monotone``: more
occluder can only darken). The default fit then minimizes mean absolute error instead
(``loss="absolute"``: a few reweighted re-solves of the same problem), and a left-right
symmetric character's fit sees every training frame twice, as baked and as its mirror pose
(``mirror``, :mod:`.mirror`). How each default was chosen, and what it measured:
``docs/model_defaults.md`` ("ProxyAO").
``ridge="auto"``: lambda per vertex from :data:`RIDGE_GRID` by cross-validation over whole
sequences when ``fit`` gets ``groups`` (up to 5 folds, from per-fold sufficient statistics,
so one pass over the frames; :func:`fold_lambdas`), else the grid's second value.

Inputs are :func:`~.spheres.skin_inputs` rows [F,12J] (``input_kind = "skin"``), not pose
features: the model carries its character's rest skin and spheres (``rig``, a
:class:`~.spheres.ProxyRig`), as a renderer has the mesh and its skin weights.

At run time (vertex shader): the skinned position and normal, a loop over the vertex's bone's
sphere list (centres and radii as per-frame uniforms, each sphere's group from a [J,S] table
by the vertex's dominant bone), the bend from two bone matrices, 21 multiply-adds.
"""

from __future__ import annotations

import numpy as np
from sklearn.base import BaseEstimator

from ..errors import AomitsubaError, ParameterError, file_error
from .mirror import TOLERANCE as MIRROR_TOLERANCE
from .mirror import Mirror
from .spheres import GROUPS, N_COEF, ProxyRig, clamped_ao, design, features, restrict, sphere_relevance

RIDGE_GRID = (1e-6, 1e-5, 1e-4, 1e-3)
DEFAULT_RIDGE = 1e-5       # reports/proxy_fit_cmu.md
#: the regressors ``monotone`` holds <= 0: the 7 group sums and the 3 penetration sums
SIGNED = np.r_[1:1 + len(GROUPS), 2 + len(GROUPS):5 + len(GROUPS)]
SWEEPS = 200               # most coordinate-descent sweeps of the monotone solve
FOLDS = 5
FRAMES_PER_PASS = 64
SHARE_FRAMES = 32          # training frames (evenly spaced) that rank the spheres per bone
DEFAULT_SHARE = 0.9        # reports/proxy_share_cmu.md (its protocol chose it)
LOSSES = ("squared", "absolute")
ABSOLUTE_STEPS = 3         # reweighting steps of loss="absolute" (reports/proxy_loss_cmu.md)
ABSOLUTE_DELTA = 0.01      # residuals below this weigh as this: ~ the 128-spp training AO's noise


class ProxyAO(BaseEstimator):
    """AO from proxy-sphere occlusion (see the module docstring).

    Parameters
    ----------
    rig : ProxyRig or None, default None
        the character's rest skin and spheres, e.g. ``ProxyRig.of(character)`` (V vertices,
        S spheres, J bones; ``fit`` needs one).
    ridge : "auto" or float >= 0, default :data:`DEFAULT_RIDGE` (1e-5)
        the penalty per frame weight; "auto": lambda per vertex from :data:`RIDGE_GRID` by
        group CV (or the grid's second value without ``groups``).
    sphere_share : float in (0, 1], default :data:`DEFAULT_SHARE` (0.9)
        per dominant bone, keep the fewest spheres that carry this share of the bone's
        occlusion spread on :data:`SHARE_FRAMES` evenly spaced training frames
        (:func:`~.spheres.sphere_relevance`, :func:`~.spheres.restrict`); the rest are left
        out of the fit and the evaluation, so a vertex costs its bone's list (its cell's,
        :func:`~.sphere_kernel.cells`), not every sphere. 1: every sphere.
    monotone : bool, default True
        hold the :data:`SIGNED` coefficients (group and penetration sums) <= 0
        (:func:`monotone_coef`); False: plain ridge.
    loss : "squared" or "absolute", default "absolute"
        the error the fit minimizes: least squares, or mean absolute error by
        :data:`ABSOLUTE_STEPS` reweighting steps from the least-squares solution (each re-solves
        the same penalized, sign-constrained problem with per frame and vertex weights
        ``1 / max(|residual|, ABSOLUTE_DELTA)``, the penalty scaled by each vertex's weight sum;
        :func:`absolute_weights`). "absolute" passes over the frames ``1 + ABSOLUTE_STEPS`` times.
    mirror : "auto", True or False, default "auto"
        fit on every training frame and its mirror pose too (:class:`~.mirror.Mirror`: the
        same motion on the other side of the body, its AO the mirror vertices', no bake).
        "auto": when the rig is
        left-right symmetric (:meth:`Mirror.of` and :meth:`Mirror.error` on the ranking frames
        within :data:`~.mirror.TOLERANCE`), else not; True: AomitsubaError when it is not.
        Evaluation is unchanged (only the fit sees the mirror frames).

    Attributes
    ----------
    coef_ : ndarray [V,21] float32
        per vertex: the coefficients of :func:`~.spheres.design`'s regressors (constant, the 7
        group sums, the squared total, the 3 penetration sums, the 9 bend entries).
    rig_ : ProxyRig
        the rig evaluated: ``rig`` with the sphere lists cut (``rig`` itself at share 1).
    ridge_ : ndarray [V] float32
        the chosen lambdas.
    mirrored_ : bool
        whether the fit used the mirror frames.
    n_features_in_ : int
        12 J, the skin inputs' width (a property of the rig).
    """

    input_kind = "skin"
    #: the model protocol's family (:mod:`.protocol`): exported by ``aomitsuba.export.proxy``
    family = "proxy"

    def __init__(self, rig: ProxyRig | None = None, ridge: str | float = DEFAULT_RIDGE,
                 sphere_share: float = DEFAULT_SHARE, monotone: bool = True, mirror: str | bool = "auto",
                 loss: str = "absolute"):
        self.rig = rig
        self.ridge = ridge
        self.sphere_share = sphere_share
        self.monotone = monotone
        self.mirror = mirror
        self.loss = loss

    @property
    def n_features_in_(self) -> int:
        return 12 * self.rig.n_joints

    def fit(self, inputs, ao, sample_weight=None, groups=None) -> "ProxyAO":
        """Fit on skin inputs [F,12J] and AO [F,V]; ``groups`` [F] sequence ids for the CV.
        With ``sphere_share`` < 1 the sphere lists are cut first (``rig_``), ranked on up to
        :data:`SHARE_FRAMES` evenly spaced frames of positive weight; the fit then uses only them."""
        if self.rig is None:
            raise ParameterError("ProxyAO needs a rig (ProxyRig.of(character))")
        x = np.asarray(inputs, np.float32)
        a = np.asarray(ao, np.float32)
        f = len(a)
        if a.ndim != 2 or a.shape[1] != len(self.rig.vertices) or len(x) != f or f < 2:
            raise AomitsubaError(f"ProxyAO.fit: AO {a.shape} and inputs {x.shape} do not match "
                                 f"{len(self.rig.vertices)} vertices (need >= 2 frames)")
        w = np.ones(f) if sample_weight is None else np.asarray(sample_weight, np.float64)
        if w.shape != (f,) or not (np.isfinite(w).all() and (w >= 0).all() and w.sum() > 0):
            raise AomitsubaError("ProxyAO.fit: sample_weight must be [F], finite, >= 0, not all 0")
        lams = self._lambdas()
        if self.loss not in LOSSES:
            raise ParameterError(f"ProxyAO: loss must be one of {', '.join(LOSSES)}, got {self.loss!r}")
        share = float(self.sphere_share)
        if not 0.0 < share <= 1.0:
            raise ParameterError(f"ProxyAO: sphere_share must be in (0, 1], got {self.sphere_share!r}")
        rank = np.flatnonzero(w > 0)
        rank = rank[np.unique(np.linspace(0, len(rank) - 1, min(SHARE_FRAMES, len(rank))).astype(int))]
        mirror = self._mirror(x[rank])
        rig = self.rig if share == 1.0 else restrict(self.rig, sphere_relevance(self.rig, x[rank]), share)
        fold = _folds(groups, f) if (groups is not None and len(lams) > 1) else np.zeros(f, int)
        if mirror is not None:     # each frame's mirror pose, in its frame's fold
            x, a, w, fold = np.concatenate([x, mirror.inputs(x)]), np.concatenate([a, mirror.ao(a)]), \
                np.concatenate([w, w]), np.concatenate([fold, fold])
            f = len(a)
        n_fold = int(fold.max()) + 1
        v = a.shape[1]
        xtx = np.zeros((n_fold, v, N_COEF, N_COEF))
        xty = np.zeros((n_fold, v, N_COEF))
        yty = np.zeros((n_fold, v))
        wsum = np.zeros(n_fold)
        for s in range(0, f, FRAMES_PER_PASS):
            d = design(features(rig, x[s:s + FRAMES_PER_PASS])).astype(np.float64)
            aa = a[s:s + FRAMES_PER_PASS].astype(np.float64)
            ww = w[s:s + FRAMES_PER_PASS]
            for k in np.unique(fold[s:s + FRAMES_PER_PASS]):
                sel = fold[s:s + FRAMES_PER_PASS] == k
                for acc, part in zip((xtx, xty, yty, wsum), normal_equations(d[sel], aa[sel], ww[sel])):
                    acc[k] += part
        if n_fold > 1:
            lam_v = fold_lambdas(xtx, xty, yty, wsum, lams)
        else:
            lam_v = np.full(v, lams[0] if len(lams) == 1 else RIDGE_GRID[1])
        solve = monotone_coef if self.monotone else ridge_coef
        coef = solve(xtx.sum(0), xty.sum(0), lam_v[:, None, None], wsum.sum())
        for _ in range(ABSOLUTE_STEPS if self.loss == "absolute" else 0):
            acc = [0.0, 0.0, 0.0]
            for s in range(0, f, FRAMES_PER_PASS):
                d = design(features(rig, x[s:s + FRAMES_PER_PASS])).astype(np.float64)
                aa = a[s:s + FRAMES_PER_PASS].astype(np.float64)
                ww = w[s:s + FRAMES_PER_PASS, None] * absolute_weights(d, aa, coef)
                acc = [t + u for t, u in zip(acc, weighted_normal_equations(d, aa, ww))]
            coef = solve(acc[0], acc[1], (lam_v * acc[2])[:, None, None], 1.0)
        self.coef_ = coef.astype(np.float32)
        self.ridge_ = lam_v.astype(np.float32)
        self.rig_ = rig
        self.mirrored_ = mirror is not None
        return self

    def summary(self) -> str:
        """"95 spheres, 28 per vertex, with mirror frames": the fitted rig and how it was fitted."""
        return self.rig_.summary() + (", with mirror frames" if getattr(self, "mirrored_", False) else "")

    def file_state(self) -> dict[str, np.ndarray]:
        """The arrays a model file stores: ``coef_``, ``ridge_``, the ``rig`` parameter as
        ``rig_<field>`` (:class:`~.spheres.ProxyRig` fields) and ``sphere_group_``, the fitted
        (cut) group table of ``rig_``."""
        return {"coef_": np.asarray(self.coef_, np.float32), "ridge_": np.asarray(self.ridge_, np.float32),
                **{"rig_" + k: v for k, v in self.rig.arrays().items()},
                "sphere_group_": self.rig_.sphere_group}

    def file_params(self) -> dict:
        """The constructor parameters a file stores (the rig: null; it is stored as arrays)."""
        return {**self.get_params(), "rig": None}

    @classmethod
    def from_file_state(cls, params: dict, arrays: dict, meta: dict, version: int = 2, where="model"):
        """The fitted ProxyAO of a model file (see :meth:`file_state`; files without
        ``sphere_group_`` evaluate the rig's own table; files from before ``mirror`` and
        ``loss`` were fitted without mirror frames and by least squares), checked; one-line
        errors naming ``where``."""
        missing = [k for k in ("coef_", "ridge_") + tuple("rig_" + f for f in ProxyRig.FIELDS) if k not in arrays]
        if missing:
            raise file_error(where, f"model file lacks {missing[0]!r}")
        params = {"mirror": False, "loss": "squared", **params}
        rig_arrays = {f: arrays["rig_" + f] for f in ProxyRig.FIELDS}
        params["rig"] = ProxyRig.from_arrays(rig_arrays, where)
        try:
            model = cls(**params)
        except (TypeError, ValueError) as e:
            raise file_error(where, f"bad estimator parameters ({e})") from None
        model.rig_ = model.rig if "sphere_group_" not in arrays else \
            ProxyRig.from_arrays({**rig_arrays, "sphere_group": arrays["sphere_group_"]}, where)
        v = len(model.rig.vertices)
        for key, shape in (("coef_", (v, N_COEF)), ("ridge_", (v,))):
            a = arrays[key]
            if a.dtype != np.float32 or a.shape != shape or not np.isfinite(a).all():
                raise file_error(where, f"{key} must be finite float32 of shape {shape}, got {a.dtype} {a.shape}")
            setattr(model, key, a)
        model.meta_ = dict(meta or {})
        return model

    def n_bytes(self) -> int:
        """:func:`proxy_bytes`."""
        return proxy_bytes(self)

    def grid(self) -> tuple[None, None]:
        """(None, None): no pose clusters or reduced dims."""
        return None, None

    def _mirror(self, x_rank) -> Mirror | None:
        """The rig's :class:`~.mirror.Mirror` when the fit uses it (see ``mirror``), else None."""
        if self.mirror not in ("auto", True, False):
            raise ParameterError(f"ProxyAO: mirror must be 'auto', True or False, got {self.mirror!r}")
        if not self.mirror:
            return None
        try:
            m = Mirror.of(self.rig)
            gap = m.error(self.rig, x_rank)
            if gap > MIRROR_TOLERANCE:
                raise AomitsubaError(f"mirror: the posed skin of the mirror poses is {gap:.2g} of the character's size "
                                     f"from the mirror image (skin weights not symmetric; tolerance {MIRROR_TOLERANCE:g})")
        except AomitsubaError:
            if self.mirror is True:
                raise
            return None
        return m

    def _lambdas(self) -> tuple:
        if isinstance(self.ridge, str):
            if self.ridge != "auto":
                raise ParameterError(f"ProxyAO: ridge must be 'auto' or a number, got {self.ridge!r}")
            return RIDGE_GRID
        lam = float(self.ridge)
        if not (np.isfinite(lam) and lam >= 0):
            raise ParameterError(f"ProxyAO: ridge must be >= 0, got {self.ridge!r}")
        return (lam,)

    def predict(self, inputs, backend: str = "drjit") -> np.ndarray:
        """[F,V] f32 AO in [0,1] from skin inputs [F,12J] ("drjit": fused kernel; "numpy")."""
        if not hasattr(self, "coef_"):
            raise AomitsubaError("ProxyAO is not fitted")
        if backend == "numpy":
            d = design(features(self.rig_, inputs, "numpy"))
            return np.clip(np.einsum("fvi,vi->fv", d, self.coef_), 0.0, 1.0).astype(np.float32)
        if backend != "drjit":
            raise AomitsubaError(f"unknown backend {backend!r} (choose numpy or drjit)")
        return clamped_ao(self.rig_, inputs, self.coef_)


def _folds(groups, f: int) -> np.ndarray:
    g = np.asarray(groups)
    if g.shape != (f,):
        raise AomitsubaError(f"ProxyAO.fit: groups has shape {g.shape}, expected ({f},)")
    _, inv = np.unique(g, return_inverse=True)
    n = int(inv.max()) + 1
    return inv % min(FOLDS, n) if n >= 2 else np.zeros(f, int)


def normal_equations(d: np.ndarray, a: np.ndarray, w: np.ndarray | None = None) -> tuple:
    """Weighted sufficient statistics of per-vertex least squares: for regressors d [F,V,C]
    (float64), AO a [F,V] and frame weights w [F] (default 1): X^T W X [V,C,C], X^T W a [V,C],
    a^T W a [V] and the weights' sum."""
    dw = d if w is None else d * w[:, None, None]
    ww = np.ones(len(d)) if w is None else w
    return (np.einsum("fvi,fvj->vij", dw, d, optimize=True), np.einsum("fvi,fv->vi", dw, a, optimize=True),
            np.einsum("f,fv->v", ww, a ** 2), float(ww.sum()))


def absolute_weights(d: np.ndarray, a: np.ndarray, coef: np.ndarray, delta: float = ABSOLUTE_DELTA) -> np.ndarray:
    """[F,V] ``1 / max(|d . coef - a|, delta)``: the weights under which a weighted least-squares
    step of regressors d [F,V,C], AO a [F,V] and coefficients coef [V,C] lowers absolute error."""
    return 1.0 / np.maximum(np.abs(np.einsum("fvi,vi->fv", d, coef) - a), delta)


def weighted_normal_equations(d: np.ndarray, a: np.ndarray, w: np.ndarray) -> tuple:
    """X^T W X [V,C,C], X^T W a [V,C] and the weight sums [V] of regressors d [F,V,C], AO a
    [F,V] and per frame and vertex weights w [F,V]."""
    dw = d * w[..., None]
    return (np.einsum("fvi,fvj->vij", dw, d, optimize=True), np.einsum("fvi,fv->vi", dw, a, optimize=True),
            w.sum(0))


def ridge_coef(xtx, xty, lam, wsum: float) -> np.ndarray:
    """[V,C] coefficients of the ridge problem with penalty ``lam * wsum`` on all but the
    constant (``lam`` a number or [V,1,1] per vertex)."""
    pen = np.eye(xtx.shape[-1])
    pen[0, 0] = 0.0
    return _solve(xtx, xty, lam * wsum * pen)


def fold_lambdas(xtx, xty, yty, wsum, grid=RIDGE_GRID) -> np.ndarray:
    """[V] per vertex the lambda of ``grid`` with the least held-out squared error, leaving
    each of K folds out in turn, from the folds' sufficient statistics (:func:`normal_equations`
    stacked: X^T X [K,V,C,C], X^T a [K,V,C], a^T a [K,V], weight sums [K])."""
    tot_xtx, tot_xty, tot_w = xtx.sum(0), xty.sum(0), np.sum(wsum)
    sse = np.zeros((len(grid), xty.shape[1]))
    for i, lam in enumerate(grid):
        for k in range(len(xtx)):
            c = ridge_coef(tot_xtx - xtx[k], tot_xty - xty[k], lam, tot_w - wsum[k])
            sse[i] += yty[k] - 2 * np.einsum("vi,vi->v", c, xty[k]) + np.einsum("vi,vij,vj->v", c, xtx[k], c)
    return np.asarray(grid)[sse.argmin(0)]


def monotone_coef(xtx, xty, lam, wsum: float, signed=SIGNED, sweeps: int = SWEEPS) -> np.ndarray:
    """[V,C] minimizer of :func:`ridge_coef`'s objective with the coefficients ``signed`` held
    <= 0, for all vertices at once: projected coordinate descent on the normal equations from
    the unconstrained solution with those coefficients clipped (at most ``sweeps`` sweeps;
    each lowers the convex objective), then polished: the system solved exactly with the
    coefficients the descent left at 0 held there, kept per vertex where it is feasible and
    lowers the objective (where the descent found the active set, the exact constrained
    minimizer)."""
    pen = lam * wsum * np.eye(xtx.shape[-1])
    pen[..., 0, 0] = 0.0
    m = xtx + pen + 1e-12 * np.eye(xtx.shape[-1])             # _solve's system
    upper = np.full(xtx.shape[-1], np.inf)
    upper[signed] = 0.0
    c = np.minimum(np.linalg.solve(m, xty[..., None])[..., 0], upper)
    diag = np.einsum("vii->vi", m)
    for _ in range(sweeps):
        before = c.copy()
        for k in range(m.shape[-1]):
            g = np.einsum("vj,vj->v", m[:, k], c) - xty[:, k]
            c[:, k] = np.minimum(c[:, k] - g / diag[:, k], upper[k])
        if np.array_equal(before, c):
            break
    held = c >= 0.0
    held[:, np.isinf(upper)] = False
    eye = np.eye(m.shape[-1], dtype=bool)
    keep = ~(held[:, :, None] | held[:, None, :])
    exact = np.linalg.solve(np.where(keep, m, eye), np.where(held, 0.0, xty)[..., None])[..., 0]

    def objective(x):
        return 0.5 * np.einsum("vi,vij,vj->v", x, m, x) - np.einsum("vi,vi->v", x, xty)

    better = (exact <= upper).all(1) & (objective(exact) <= objective(c))
    c[better] = exact[better]
    return c


def _solve(xtx, xty, pen) -> np.ndarray:
    """Batched ridge solve [V,C,C] x [V,C] (-> [V,C]); a tiny jitter keeps unused regressors
    (a group no sphere of a vertex belongs to) from making the system singular."""
    m = xtx + pen + 1e-12 * np.eye(xtx.shape[-1])
    return np.linalg.solve(m, xty[..., None])[..., 0]


def proxy_bytes(model: ProxyAO) -> int:
    """Bytes a renderer needs beyond the mesh and its skin (float32): 21 coefficients per
    vertex, per sphere its bone, centre and radius, the [J,S] u8 group table and the [J] u8
    parent table."""
    v, s, j = len(model.rig.vertices), len(model.rig.sphere_bone), model.rig.n_joints   # cut or not
    return 4 * N_COEF * v + 20 * s + j * s + j
