"""CLI commands of the model stage: ``aomitsuba fit`` and ``aomitsuba evaluate``."""

from __future__ import annotations

import json
import time
from pathlib import Path

import typer

from ..errors import AomitsubaError


def _ints(text: str, what: str) -> tuple[int, ...]:
    try:
        return tuple(int(t) for t in text.split(",") if t.strip())
    except ValueError:
        raise AomitsubaError(f"{what} must be comma-separated integers, got {text!r}") from None


def _print_table(rows: list[dict]) -> None:
    from rich.console import Console
    from rich.table import Table
    t = Table(title="model search (cross-validated by sequence, smallest first)")
    for col in ("method", "clusters", "dims", "bytes", "CV mean abs error", "status"):
        t.add_column(col, justify="right" if col not in ("status", "method") else "left")
    for r in rows:
        e = r["cv_mean_abs_error"]
        t.add_row(r["method"], str(r["clusters"] or "-"), str(r["dims"] or "-"), f"{r['bytes']:,}",
                  "-" if e is None else f"{e:.5f}", r["status"])
    Console().print(t)


def fit(ds: Path = typer.Argument(..., help="dataset (bake zarr, or .npz from `dataset export`)"),
        out: Path = typer.Option(..., "--out", help="model file to write (.npz)"),
        method: str = typer.Option(None, help="proxy (the default for a zarr dataset: proxy-sphere "
                                              "occlusion, the most accurate on motion it never saw, "
                                              "reports/accuracy_cmu.md) | clustered (the paper's; the "
                                              "default for an .npz export, which has no motions) | "
                                              "regional (one clustered model per body region) | "
                                              "global-linear | static | nearest-cluster"),
        clusters: int = typer.Option(None, help="k-means clusters K (default 5; given alone: "
                                                "--method clustered)"),
        dims: int = typer.Option(None, help="PCA dims per cluster D (default 5; given alone: "
                                            "--method clustered)"),
        blend: int = typer.Option(None, help="clusters blended per pose (clustered only; default 3)"),
        reduction: str = typer.Option(None, help="per-cluster reduction: pca (the paper's; default) | "
                                                 "rrr (reduced-rank regression)"),
        auto: bool = typer.Option(False, "--auto", help="search clusters x dims of --method clustered "
                                                         "or regional, and the proxy model (zarr datasets), "
                                                         "for the smallest that meets --max-error"),
        max_error: float = typer.Option(None, help="--auto: budget on CV mean abs error"),
        max_bytes: int = typer.Option(None, help="--auto: budget on model bytes"),
        grid_clusters: str = typer.Option("2,5,10,15", help="--auto: clusters to try"),
        grid_dims: str = typer.Option("2,5,10,15", help="--auto: dims to try"),
        folds: int = typer.Option(3, help="--auto: cross-validation folds (by sequence)"),
        sphere_share: float = typer.Option(None, help="proxy: per bone keep the fewest spheres that carry "
                                                      "this share of its occlusion spread, in (0, 1] "
                                                      "(1: every sphere; default ProxyAO's)"),
        loss: str = typer.Option(None, help="proxy: the error the fit minimizes: squared | "
                                            "absolute (default; reports/proxy_loss_cmu.md)"),
        seed: int = typer.Option(0, help="k-means seed")) -> None:
    """Fit an AO model to a baked dataset: by default the model the project recommends, the
    proxy-sphere model (needs the zarr dataset, whose motions give the skinning matrices; an .npz
    export gets the paper's clustered model, and says so). --clusters/--dims/--blend/--reduction
    with no --method mean the paper's clustered model. --auto searches a family for the
    smallest model within a budget."""
    from ..atomic import refuse_overwrite
    from ..model.data import load_training_data, training_meta
    from ..model.io import model_bytes, save_model
    from ..model.select import select_model
    refuse_overwrite([out], [ds])
    shaped = [f"--{n}" for n, v in (("clusters", clusters), ("dims", dims), ("blend", blend),
                                    ("reduction", reduction)) if v is not None]
    if method is None:
        method = "clustered" if shaped and not auto else default_method(ds, auto)
    if shaped and method in ("proxy", "static", "global-linear"):
        raise AomitsubaError(f"{', '.join(shaped)} shape the clustered and regional models, not --method {method}")
    clusters, dims = 5 if clusters is None else clusters, 5 if dims is None else dims
    blend, reduction = 3 if blend is None else blend, "pca" if reduction is None else reduction
    if sphere_share is not None and (method != "proxy" or auto or not 0.0 < sphere_share <= 1.0):
        raise AomitsubaError("--sphere-share takes a number in (0, 1] and goes with --method proxy (not --auto)")
    from ..model.proxy import LOSSES
    if loss is not None and (method != "proxy" or auto or loss not in LOSSES):
        raise AomitsubaError("--loss takes squared or absolute and goes with --method proxy (not --auto)")
    features, ao, _, labels, sequence, meta = load_training_data(ds)
    p = features.shape[1]
    grid = tuple(d for d in _ints(grid_dims, "--grid-dims") if d <= p)  # --auto: beyond P is moot
    if (not auto and dims > p) or (auto and not grid):
        raise AomitsubaError(f"{ds}: {'--grid-dims' if auto else '--dims'} "
                             f"{grid_dims if auto else dims} exceeds its {p} pose features")
    t0 = time.perf_counter()
    regions = None
    if method == "regional":
        from ..model.regions import dataset_regions
        regions = dataset_regions(meta, ds, ao.shape[1])
        if regions is None:
            raise AomitsubaError(f"{ds}: --method regional needs a dataset that names its character")
    if auto:
        if max_error is None:
            raise AomitsubaError("--auto needs --max-error")
        if method not in ("clustered", "regional"):
            raise AomitsubaError(f"--auto searches the clustered or regional family (and the proxy "
                                 f"model), not {method!r}")
        # the regional family keeps its own defaults (RRR, relevance-weighted features)
        family = {} if regions is not None else {"reduction": reduction}
        proxy = _proxy_candidate(ds, meta)
        sel = select_model(features, ao, sequence, max_error, max_bytes,
                           clusters=_ints(grid_clusters, "--grid-clusters"),
                           dims=grid, n_folds=folds, labels=labels,
                           regions=regions, proxy=proxy, n_blend=blend, random_state=seed, **family)
        _print_table(sel.table)
        if sel.model is None:
            raise AomitsubaError(f"{ds}: no model in the grid meets --max-error {max_error}"
                                 + (f" within --max-bytes {max_bytes}" if max_bytes else ""))
        model = sel.model
    elif method == "proxy":
        from ..model.data import skin_inputs_of
        from ..model.proxy import ProxyAO
        from ..model.spheres import ProxyRig
        x, character = skin_inputs_of(ds, meta)
        opts = {k: v for k, v in (("sphere_share", sphere_share), ("loss", loss)) if v is not None}
        model = ProxyAO(ProxyRig.of(character), **opts).fit(x, ao, groups=sequence)
    else:
        # sequence ids: ridge lambdas cross-validated over whole sequences (ProxyAO: only with ridge="auto")
        from ..model import make_estimator
        model = make_estimator(method, clusters, dims, blend=blend, seed=seed, reduction=reduction,
                               regions=regions).fit(features, ao, groups=sequence)
    model.meta_ = training_meta(ds, meta, ao.shape[1], len(ao), time.perf_counter() - t0)
    save_model(model, out)
    print(f"{out}: {type(model).__name__} {model.summary()} "
          f"{model_bytes(model):,} bytes, fitted on {len(ao)} frames x {ao.shape[1]} vertices "
          f"in {model.meta_['fit_seconds']:.1f} s")


def default_method(ds, auto: bool) -> str:
    """The method ``fit`` uses when none is given: the proxy model on a zarr dataset (--auto:
    the regional family, with the proxy model among its candidates), the clustered model on an
    .npz export (it has no motions for the proxy model's inputs; said on stdout)."""
    if Path(ds).suffix == ".npz":
        print(f"{ds}: an .npz export has no motions, so not the proxy model: fitting the paper's "
              "clustered model (--method clustered)")
        return "clustered"
    return "regional" if auto else "proxy"


def _proxy_candidate(ds, meta):
    """(rig, skin inputs) of the dataset for --auto, or None (said) when it has no motions."""
    from ..model.data import skin_inputs_of
    from ..model.spheres import ProxyRig
    if Path(ds).suffix == ".npz":
        print(f"{ds}: an .npz export has no motions; the proxy model is not searched")
        return None
    x, character = skin_inputs_of(ds, meta)
    return ProxyRig.of(character), x


def evaluate(model_path: Path = typer.Argument(..., metavar="MODEL", help="model file"),
             ds: Path = typer.Argument(..., help="dataset to score against"),
             as_json: bool = typer.Option(False, "--json", help="print JSON"),
             backend: str = typer.Option("drjit", help="drjit|numpy")) -> None:
    """Score a model against a dataset's AO."""
    from ..export import load_model_file as load_model
    from ..model.data import check_character, load_training_data
    from ..model.evaluate import evaluate_model

    model = load_model(model_path)
    features, ao, std_error, labels, _, meta = load_training_data(ds)
    check_character(model, meta, ds)
    if model.input_kind == "skin":
        from ..model.data import skin_inputs_of
        features = skin_inputs_of(ds, meta)[0]
    rep = evaluate_model(model, features, ao, std_error, labels, meta.get("spp"), backend)
    if as_json:
        print(json.dumps(rep, indent=2))
        return
    noise = "unknown" if rep["gt_noise"] is None else f"{rep['gt_noise']:.4f}"
    print(f"{model_path} on {ds}: mean abs error {rep['mean_abs_error']:.5f}, rmse {rep['rmse']:.5f}, "
          f"p99 {rep['p99_abs_error']:.4f}, max {rep['max_abs_error']:.4f} "
          f"({rep['frames']} frames x {rep['vertices']} vertices; GT {rep['gt_spp']} spp, noise {noise})")
    for name, err in rep.get("per_class", {}).items():
        print(f"  {name}: {err:.5f}")
    print(f"  model {rep['model_bytes']:,} bytes, {rep['eval_ms_per_frame']:.3f} ms/frame ({backend})")


def register(app: typer.Typer) -> None:
    """Add this stage's commands to the main app."""
    app.command("fit")(fit)
    app.command("evaluate")(evaluate)
