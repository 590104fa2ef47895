"""The report's charts (matplotlib, Agg, PNG written atomically via :func:`save_figure`).

Each function takes plain arrays and a path and returns the path.
"""

from __future__ import annotations

import math

import numpy as np

from .metrics import save_figure


def _plt():
    import matplotlib  # deferred: slow, and its backend is chosen here
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def pareto_front(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """[N] bool: points not dominated when minimizing both x and y (NaNs never on it)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = np.isfinite(x) & np.isfinite(y)
    front = np.zeros(len(x), bool)
    for i in np.flatnonzero(ok):
        dominated = ok & (x <= x[i]) & (y <= y[i]) & ((x < x[i]) | (y < y[i]))
        front[i] = not dominated.any()
    return front


def frame_errors_plot(path, errors: np.ndarray, sequence: np.ndarray, switches: np.ndarray | None = None,
                      noise: np.ndarray | None = None, labels: np.ndarray | None = None,
                      title: str = "Per-frame error") -> str:
    """Per-frame mean abs error over the concatenated test sequences.

    Args:
        errors: [F]; sequence: [F] (boundaries drawn as thin grey lines).
        switches: [F] bool, frame where the nearest cluster differs from the previous frame's
            (red ticks at the bottom).
        noise: [F] optional mean GT standard error per frame (the GT's own uncertainty).
        labels: [F] motion class, written above each sequence.
    """
    plt = _plt()
    f = len(errors)
    fig, ax = plt.subplots(figsize=(9, 3.2), dpi=100)
    t = np.arange(f)
    ax.plot(t, errors, lw=1.0, color="C0", label="model mean |error|")
    if noise is not None:
        ax.plot(t, noise, lw=0.8, color="0.5", ls="--", label="GT std error (mean)")
    top = float(np.nanmax(errors)) * 1.15 if f else 1.0
    seq = np.asarray(sequence)
    starts = np.flatnonzero(np.r_[True, seq[1:] != seq[:-1]])
    for s in starts[1:]:
        ax.axvline(s - 0.5, color="0.8", lw=0.6)
    if labels is not None:
        ends = np.r_[starts[1:], f]
        for s, e in zip(starts, ends):
            if e - s > f / 40:
                ax.text((s + e) / 2, top * 0.97, str(labels[s]), ha="center", va="top", fontsize=6, color="0.35")
    if switches is not None and np.any(switches):
        sw = np.flatnonzero(switches)
        ax.plot(sw, np.zeros(len(sw)), "|", color="C3", ms=10, mew=1.0, label="cluster switch")
    ax.set_xlim(-0.5, max(f - 0.5, 0.5))
    ax.set_ylim(0, top)
    ax.set_xlabel("test frame (sequences concatenated)")
    ax.set_ylabel("mean |AO error|")
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=7, loc="upper right", bbox_to_anchor=(1.0, 0.9))
    return save_figure(fig, path)


def histogram_plot(path, abs_errors: np.ndarray, noise_level: float | None = None,
                   title: str = "Error histogram") -> str:
    """Histogram (log count) of per-vertex-per-frame absolute errors; the GT noise as a line."""
    plt = _plt()
    e = np.asarray(abs_errors, float).ravel()
    fig, ax = plt.subplots(figsize=(5, 3.2), dpi=100)
    hi = max(float(np.quantile(e, 0.9999)), 1e-6) if e.size else 1.0
    ax.hist(np.clip(e, 0, hi), bins=80, range=(0, hi), color="C0", log=True)
    for q, ls in ((0.5, "-"), (0.99, "--")):
        if e.size:
            ax.axvline(np.quantile(e, q), color="k", ls=ls, lw=0.8, label=f"{int(q * 100)}th pct {np.quantile(e, q):.4f}")
    if noise_level is not None:
        ax.axvline(noise_level, color="C2", lw=1.0, label=f"GT noise (mean std err) {noise_level:.4f}")
    ax.set_xlabel("|AO error| per vertex and frame")
    ax.set_ylabel("count")
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=7)
    return save_figure(fig, path)


METHOD_STYLE = {"static": ("C7", "s"), "global-linear": ("C1", "D"), "nearest-cluster": ("C2", "v"),
                "clustered+MLS": ("C0", "o"), "GT bake": ("C3", "*"), "model": ("k", "P"),
                "clustered": ("C0", "o"), "regional": ("C4", "^"), "proxy": ("C5", "P")}


def _pareto_panel(ax, points: list[dict], key: str, xlabel: str, label_methods) -> None:
    """One log-log panel of ``points`` (``key`` against ``error``) with its Pareto front."""
    err = np.array([p["error"] for p in points], float)
    x = np.array([p[key] for p in points], float)
    seen = set()
    for p, xi, yi in zip(points, x, err):
        c, mk = METHOD_STYLE.get(p["method"], ("k", "x"))
        ax.scatter(xi, yi, color=c, marker=mk, s=70 if p["method"] in ("model", "GT bake") else 30,
                   label=None if p["method"] in seen else p["method"], zorder=3,
                   edgecolor="k" if p["method"] == "model" else None)
        seen.add(p["method"])
        if p["method"] in label_methods:
            ax.annotate(p["label"], (xi, yi), fontsize=6, xytext=(3, 3), textcoords="offset points")
    front = pareto_front(x, err)
    if front.any():
        o = np.argsort(x[front])
        ax.step(x[front][o], err[front][o], where="post", color="k", lw=1.0, alpha=0.6, zorder=2,
                label="Pareto front")
        ax.scatter(x[front], err[front], facecolor="none", edgecolor="k", s=140, lw=0.8, zorder=4)
    ax.set_xscale("log"), ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.grid(True, which="both", alpha=0.25)


def speed_accuracy_plot(path, points: list[dict], title: str = "Speed vs accuracy") -> str:
    """Two panels, eval time per frame and bytes (log x) against mean error (log y).

    Args:
        points: dicts with ``method`` (a key of :data:`METHOD_STYLE`), ``label``,
            ``time_s`` (per frame), ``bytes`` and ``error``.
    The Pareto front (fastest/smallest for its error) is drawn per panel over all points.
    """
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), dpi=100, sharey=True)
    named = ("GT bake", "static", "global-linear", "model")
    _pareto_panel(axes[0], points, "time_s", "evaluation time per frame (s)", named)
    _pareto_panel(axes[1], points, "bytes", "bytes (model; GT bake: table of the test frames)", named)
    axes[0].set_ylabel("mean |AO error| vs reference")
    axes[1].legend(fontsize=7, loc="lower left")
    fig.suptitle(title, fontsize=10)
    return save_figure(fig, path)


def bytes_accuracy_plot(path, points: list[dict], title: str, label_methods=None) -> str:
    """One panel: bytes per vertex (log x) against mean error (log y), the points of
    ``label_methods`` (default all) labelled, the Pareto front marked. ``points``: dicts with
    ``method``, ``label``, ``bytes``, ``error``."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4.6), dpi=100)
    _pareto_panel(ax, points, "bytes", "bytes per vertex (float32 model)",
                  {p["method"] for p in points} if label_methods is None else set(label_methods))
    ax.set_ylabel("mean |AO error|, held-out subjects")
    ax.legend(fontsize=7, loc="lower left")
    fig.suptitle(title, fontsize=10)
    return save_figure(fig, path)


def bars_plot(path, names: list[str], series: dict[str, list[float]], ylabel: str, title: str,
              hline: float | None = None, hline_label: str = "") -> str:
    """Grouped bars: one group per name, one bar per series."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(max(4, 1.0 * len(names) + 2), 3.2), dpi=100)
    n = max(len(series), 1)
    w = 0.8 / n
    for i, (lab, vals) in enumerate(series.items()):
        ax.bar(np.arange(len(names)) + (i - (n - 1) / 2) * w, vals, w, label=lab)
    if hline is not None:
        ax.axhline(hline, color="C3", ls="--", lw=1, label=hline_label)
    ax.set_xticks(np.arange(len(names)), names, fontsize=8)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=7)
    return save_figure(fig, path)


def transitions_plot(path, dm: np.ndarray, dg: np.ndarray, switch: np.ndarray, title: str) -> str:
    """Frame-to-frame AO change of model and GT per transition, switches marked."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(9, 3.0), dpi=100)
    t = np.arange(len(dm))
    ax.plot(t, dg, color="0.5", lw=0.8, label="GT  mean |AO(t+1) - AO(t)|")
    ax.plot(t, dm, color="C0", lw=1.0, label="model")
    if np.any(switch):
        sw = np.flatnonzero(switch)
        ax.scatter(sw, dm[sw], color="C3", s=14, zorder=3, label="cluster switch")
    ax.set_xlabel("consecutive-frame transition (test sequences)")
    ax.set_ylabel("mean |dAO|")
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=7)
    return save_figure(fig, path)


def noise_plot(path, spp: list[int], model_error: list[float], gt_noise: list[float] | None, title: str) -> str:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5, 3.2), dpi=100)
    ax.plot(spp, model_error, "o-", color="C0", label="model fitted on spp data")
    if gt_noise is not None:
        ax.plot(spp, gt_noise, "s--", color="0.5", label="the spp data itself")
    ax.set_xscale("log", base=2), ax.set_yscale("log")
    ax.set_xlabel("training samples per vertex")
    ax.set_ylabel("mean |error| vs reference")
    ax.set_title(title, fontsize=10)
    ax.grid(True, which="both", alpha=0.25)
    ax.legend(fontsize=7)
    return save_figure(fig, path)


def extrapolation_plot(path, distance, error, bin_edges, bin_error, title: str) -> str:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5, 3.2), dpi=100)
    ax.scatter(distance, error, s=5, alpha=0.4, color="C0", label="test frames")
    centres = 0.5 * (np.asarray(bin_edges[:-1]) + np.asarray(bin_edges[1:]))
    ax.plot(centres, bin_error, "o-", color="C3", label="bin mean")
    ax.set_xlabel("distance to nearest cluster (cluster-scale units)")
    ax.set_ylabel("mean |AO error|")
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=7)
    return save_figure(fig, path)


def grid_plot(path, clusters, dims, error: np.ndarray, title: str, mark: tuple | None = None) -> str:
    """Heatmap of error over clusters (rows) x dims (columns), values written in the cells."""
    plt = _plt()
    e = np.asarray(error, float)
    fig, ax = plt.subplots(figsize=(1.0 * len(dims) + 2.5, 0.6 * len(clusters) + 1.6), dpi=100)
    finite = e[np.isfinite(e)]
    im = ax.imshow(e, cmap="viridis_r", aspect="auto",
                   vmin=finite.min() if finite.size else 0, vmax=finite.max() if finite.size else 1)
    for i in range(e.shape[0]):
        for j in range(e.shape[1]):
            ax.text(j, i, "fail" if not math.isfinite(e[i, j]) else f"{e[i, j]:.4f}", ha="center",
                    va="center", fontsize=7, color="w" if math.isfinite(e[i, j]) and e[i, j] > np.median(finite) else "k")
    if mark is not None and mark[0] in clusters and mark[1] in dims:
        ax.add_patch(plt.Rectangle((dims.index(mark[1]) - 0.5, clusters.index(mark[0]) - 0.5), 1, 1,
                                   fill=False, ec="C3", lw=2))
    ax.set_xticks(range(len(dims)), dims), ax.set_yticks(range(len(clusters)), clusters)
    ax.set_xlabel("PCA dims per cluster"), ax.set_ylabel("clusters")
    ax.set_title(title, fontsize=10)
    fig.colorbar(im, ax=ax, label="mean |error|")
    return save_figure(fig, path)


def curve_plot(path, x, ys: dict[str, list[float]], xlabel: str, ylabel: str, title: str,
               logx: bool = False) -> str:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5, 3.2), dpi=100)
    for lab, y in ys.items():
        ax.plot(x, y, "o-", label=lab)
    if logx:
        ax.set_xscale("log", base=2)
    ax.set_xlabel(xlabel), ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.grid(True, alpha=0.25)
    ax.legend(fontsize=7)
    return save_figure(fig, path)
