"""The main job: the whole pipeline on the embedded default, in minutes.

synthesize -> bake -> fit (automatic selection) -> export (.aoz, .glb, .glsl) -> validate.
MakeHuman when its CC0 assets can be fetched, the procedural character otherwise. Sizes are
chosen so the run takes a few minutes on 2 cores; the numbers it prints are real but come from
a small library (for the committed figures see ``reports/``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from rich.console import Console

from .errors import AomitsubaError


@dataclass(frozen=True)
class DemoPlan:
    """Sizes of a demo run."""

    frames: int = 1200          # synthetic library frames (five classes, ~8 sequences each)
    spp: int = 128              # training bake
    test_fraction: float = 0.25  # sequences held out (per class) for validation
    model_error: float = 0.02   # --auto budget for the model's own mean abs error (see run_demo)
    grid_clusters: tuple = (2, 5, 10)
    grid_dims: tuple = (2, 5, 10)


def pick_character(console: Console, requested: str | None) -> str:
    """``requested``, or MakeHuman if its assets are cached or can be fetched, else procedural."""
    if requested:
        return requested
    from .character.assets import fetch_assets
    try:
        fetch_assets()
        return "makehuman"
    except AomitsubaError as e:
        console.print(f"[yellow]MakeHuman assets unavailable ({e}); using the procedural character[/]")
        return "procedural"


def gt_noise_mae(std_error: np.ndarray) -> float:
    """Mean abs error of the GT noise implied by per-vertex standard errors (Gaussian: sqrt(2/pi) s)."""
    return float(np.sqrt(2 / np.pi) * np.mean(std_error, dtype=np.float64))


def run_demo(out: Path, character: str | None = None, plan: DemoPlan = DemoPlan(),
             data: Path = Path("data/demo"), browser: bool = True) -> Path:
    """Run every stage; returns the path of report.html."""
    from .bake.bake import bake
    from .bake.dataset import Dataset
    from .character import load_character
    from .export.exporter import export
    from .model import ClusteredAO
    from .model.data import training_meta
    from .model.io import model_bytes, save_model
    from .model.select import select_model
    from .motion.synth import synthesize
    from .validate.inputs import load_inputs
    from .validate.report import Settings, run_validation
    from .validate.stability import holdout_split

    console = Console(stderr=True)
    t_start = time.perf_counter()
    out, data = Path(out), Path(data)
    out.mkdir(parents=True, exist_ok=True)
    data.mkdir(parents=True, exist_ok=True)

    def step(n: int, text: str) -> None:
        console.rule(f"[bold]{n}/6 {text}[/]  ({time.perf_counter() - t_start:.0f} s)")

    step(1, "character and motion")
    name = pick_character(console, character)
    char = load_character(name)
    motion = synthesize(frames=plan.frames, seed=0)
    console.print(f"{name}: {char.n_vertices:,} vertices, {len(char.faces):,} triangles; "
                  f"synthetic library {motion.n_frames} frames {motion.classes()}")

    step(2, f"bake ground truth ({plan.spp} spp, Mitsuba)")
    ds_path = data / f"{name}-{plan.frames}f-{plan.spp}spp.zarr"
    with console.status("baking") as status:
        def progress(p):
            s = max(p.seconds, 1e-9)
            status.update(f"baking {p.frames_done}/{p.frames_total} frames, "
                          f"{p.rays_this_run / s / 1e6:.1f} M rays/s")
        summary = bake(char, [motion], ds_path, plan.spp, progress=progress)
    console.print(f"{ds_path}: {summary.frames_total} frames ({summary.frames_baked} baked now, "
                  f"{summary.rays_per_second / 1e6:.1f} M rays/s)")

    step(3, "fit: smallest model within the error budget")
    ds = Dataset.open(ds_path)
    labels, sequence = ds.labels, ds.sequence  # each property reads the store: read once
    test = holdout_split(labels, sequence, plan.test_fraction)
    train = ~test
    # CV scores against the noisy training GT: independent errors add in quadrature, so a model
    # error e shows up as about sqrt(e^2 + noise^2).
    noise = gt_noise_mae(ds.std_error[train])
    budget = float(np.hypot(plan.model_error, noise))
    console.print(f"training GT noise {noise:.4f} (mean abs, from the bake's standard errors); "
                  f"budget: model error {plan.model_error} -> {budget:.4f} cross-validated mean abs error")
    t0 = time.perf_counter()
    x, ao = ds.features[train], ds.ao[train]
    sel = select_model(x, ao, sequence[train], budget, labels=labels[train],
                       clusters=plan.grid_clusters, dims=plan.grid_dims)
    for row in sel.table:
        e = row["cv_mean_abs_error"]
        console.print(f"  K={row['clusters']:>2} D={row['dims']:>2} {row['bytes']:>10,} B  "
                      f"CV {'-' if e is None else f'{e:.4f}'}  {row['status']}")
    model = sel.model
    if model is None:  # say so, and go on with the most accurate candidate for the report
        best = min((r for r in sel.table if r["cv_mean_abs_error"] is not None),
                   key=lambda r: r["cv_mean_abs_error"])
        console.print(f"[yellow]no model in the grid meets the budget {budget:.4f}; continuing with "
                      f"the most accurate, K={best['clusters']} D={best['dims']}[/]")
        model = ClusteredAO(n_clusters=best["clusters"], n_dims=best["dims"])
        model.fit(x, ao, groups=sequence[train])
    model.meta_ = training_meta(ds_path, ds.attrs, ds.attrs["n_vertices"], train.sum(),
                                time.perf_counter() - t0,
                                f"holdout_split(test_fraction={plan.test_fraction}): training sequences")
    model_path = out / "model.npz"
    save_model(model, model_path)
    console.print(f"{model_path}: K={model.coef_.shape[0]} D={model.coef_.shape[2] - 1}, "
                  f"{model_bytes(model):,} bytes")

    step(4, "export .aoz, .glb, .glsl")
    for fmt, quant, suffix in (("aoz", "u8", ".aoz"), ("gltf", "f16", ".glb"), ("glsl", "f16", ".glsl")):
        res = export(model, out / f"model-{quant}{suffix}", fmt, quant)
        for path, size in res.files.items():
            console.print(f"  {path}: {size:,} bytes ({size / res.n_vertices:.1f} B/vertex)")

    step(5, "validate: images, metrics, stability")
    settings = Settings(test_fraction=plan.test_fraction, image_frames=2, ref_frames=8,
                        image_scale=0.75, cameras=("front", "armpit", "knee"),
                        bake_spps=(16, 64, 256), noise_spps=(64, 256, 1024), noise_frames=60,
                        grid_clusters=plan.grid_clusters, grid_dims=plan.grid_dims,
                        tiny_multiples=(1, 2, 4), timing_repeats=2, browser=browser)
    inputs = load_inputs(model_path, ds_path, name, work=out / "_work")
    metrics = run_validation(inputs, out, settings, command="aomitsuba demo")

    step(6, "done")
    report = out / "report.html"
    verdict = "PASS" if metrics["passed"] else "FAIL (see the report's threshold table)"
    console.print(f"validation {verdict}; {time.perf_counter() - t_start:.0f} s in all")
    print(report)
    return report
