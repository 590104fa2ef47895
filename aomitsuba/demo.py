"""The main job: the whole pipeline on the embedded default and real motion, in minutes.

real motion (the shipped CMU library) -> bake -> fit (automatic selection) -> export (.aoz,
.glb, .glsl) -> validate on a subject the model never saw. MakeHuman when its CC0 assets can
be fetched, the procedural character otherwise. Training: every clip of subjects 1, 5, 6 and 7
at 3 fps (climbing, dance, basketball, walks); test: subject 3 (walking on uneven terrain) at
10 fps, held out by label (``*:s3``). Sizes keep the run within about 7 minutes on 2 cores; its
numbers are real but come from a small library (for the committed figures see ``reports/``).

The ``--auto`` budget is relative, so it means the same whatever the data: the model's own
cross-validated error at most half of the static baseline's on the same folds (the
``static_ratio`` threshold of validation), the training GT's noise added in quadrature to both.
The candidates are the regional family (:class:`~aomitsuba.model.RegionalAO`, the best
pose-space model on real motion held out by subject in ``reports/table1_cmu``) and the
proxy-sphere model (:class:`~aomitsuba.model.ProxyAO`, the best of all in
``reports/accuracy_cmu``), tried smallest first; ``DemoPlan(method="clustered")`` searches the
paper's single clustering instead, ``DemoPlan(proxy=False)`` leaves the proxy model out. Validation uses the real-motion thresholds
(``aomitsuba/validate/real_motion.toml``). ``OUT/demo.json`` records the verdict and when each
stage began (seconds; ``total_s``, ``cpus``): the figures the README's timings come from.
"""

from __future__ import annotations

import glob
import json
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from rich.console import Console

from .atomic import write_text
from .bake.bake import bake
from .bake.dataset import Dataset
from .bake.scene import load_motion
from .character import load_character
from .character.assets import fetch_assets
from .character.gltf_file import is_gltf, split_spec
from .character.regions import body_regions
from .errors import AomitsubaError
from .export.exporter import export
from .export.gltf_into import read_into, save_into
from .export.viewer import build_viewer
from .model import ClusteredAO, ProxyAO, RegionalAO, StaticAO
from .model.data import training_meta
from .model.io import model_bytes, save_model
from .model.select import cv_folds, select_model
from .model.spheres import ProxyRig, skin_inputs
from .motion.cmu import CREDIT, cmu_library
from .motion.retarget import check_drivable
from .validate.inputs import load_inputs
from .validate.report import Settings, run_validation
from .validate.stability import label_holdout
from .validate.thresholds import REAL_MOTION_THRESHOLDS, load_thresholds


@dataclass(frozen=True)
class DemoPlan:
    """Sizes of a demo run."""

    train_subjects: tuple = (1, 5, 6, 7)   # every clip of these, at train_fps
    train_fps: float = 3.0
    test_subject: int = 3       # validation, never trained on (walking on uneven terrain)
    test_fps: float = 10.0
    spp: int = 128              # bake
    static_share: float = 0.5   # --auto budget: model CV error <= this x static's (see above)
    method: str = "regional"    # the pose family --auto searches (clustered: the paper's single clustering)
    proxy: bool = True          # the proxy-sphere model is a candidate too (aomitsuba.model.proxy)
    grid_clusters: tuple = (2, 5)
    grid_dims: tuple = (2, 5)

    @property
    def hold_out(self) -> str:
        return f"*:s{self.test_subject}"


def pick_character(console: Console, requested: str | None) -> str:
    """``requested``, or MakeHuman if its assets are cached or can be fetched, else procedural."""
    if requested:
        return requested
    try:
        fetch_assets()
        return "makehuman"
    except AomitsubaError as e:
        console.print(f"[yellow]MakeHuman assets unavailable ({e}); using the procedural character[/]")
        return "procedural"


def gt_noise_mae(std_error: np.ndarray) -> float:
    """Mean abs error of the GT noise implied by per-vertex standard errors (Gaussian: sqrt(2/pi) s)."""
    return float(np.sqrt(2 / np.pi) * np.mean(std_error, dtype=np.float64))


def static_cv_error(x, ao, sequence, labels, n_folds: int = 3) -> float:
    """Static AO's mean abs error over :func:`~aomitsuba.model.select.cv_folds` (the folds
    ``select_model`` scores its candidates on)."""
    total = 0.0
    for tr, te in cv_folds(sequence, labels, n_folds):
        m = StaticAO().fit(x[tr], ao[tr])
        total += float(np.abs(m.predict(x[te]).astype(np.float64) - ao[te]).sum())
    return total / ao.size


def held_out_animations(names) -> tuple[str, ...]:
    """The animations a demo on a character's own animations validates on: ``ceil(n / 5)`` of the
    ``n`` names (at least one; n >= 2), spread evenly over the file's order (fixed before any
    score: the rest train)."""
    names = list(dict.fromkeys(names))
    if len(names) < 2:
        raise AomitsubaError(f"a demo on the character's own animations needs at least 2 of them "
                             f"(one to hold out), got {len(names)}")
    k = -(-len(names) // 5)
    return tuple(names[int((i + 0.5) * len(names) / k)] for i in range(k))


def _motions(console, char, motion: str | None, plan: DemoPlan):
    """(motions to bake, hold-out label globs, what they are) for the demo's character."""
    if motion is None:   # the shipped CMU library, retargeted
        check_drivable(char)
        train = cmu_library(plan.train_subjects, fps=plan.train_fps)
        test = cmu_library((plan.test_subject,), fps=plan.test_fps)
        n_clips = len(np.unique(train.sequence)) + len(np.unique(test.sequence))
        console.print(f"real motion: {n_clips} CMU clips, training subjects {plan.train_subjects} at "
                      f"{plan.train_fps:g} fps ({train.n_frames} frames {train.classes()}), test subject "
                      f"{plan.test_subject} at {plan.test_fps:g} fps ({test.n_frames} frames {test.classes()})")
        console.print(f"[dim]{CREDIT}[/]")
        what = (f"cmu-s{''.join(map(str, plan.train_subjects))}-{plan.train_fps:g}fps-"
                f"s{plan.test_subject}-{plan.test_fps:g}fps")
        return [train, test], (plan.hold_out,), what
    own = load_motion(motion, where="--motion")
    if own.native and own.joints != tuple(char.skeleton.names):
        raise AomitsubaError(f"--motion {motion}: its joints are not the bones of {char.name} "
                             "(give the character's own file)")
    held = held_out_animations(own.labels)
    console.print(f"own animations: {len(set(own.labels))} of {motion} ({own.n_frames} frames at "
                  f"{own.fps:g} fps); held out for validation: {', '.join(held)}")
    return [own], tuple(glob.escape(h) for h in held), f"{Path(str(motion)).stem}-own"


def run_demo(out: Path, character: str | None = None, plan: DemoPlan = DemoPlan(),
             data: Path = Path("data/demo"), browser: bool = True, motion: str | None = None) -> Path:
    """Run every stage; returns the path of report.html. ``character``: a name, character TOML or
    glTF file (default MakeHuman or procedural); ``motion``: None (the shipped CMU library,
    retargeted; validated on a subject never trained on) or the character's own animations
    (``model.glb``, a motion ``.npz``; validated on :func:`held_out_animations`). A glTF
    character also gets the AO written into a copy of its file and a viewer folder."""
    console = Console(stderr=True)
    t_start = time.perf_counter()
    out, data = Path(out), Path(data)
    stages: dict[str, float] = {}   # stage -> seconds since the start when it began

    def step(n: int, text: str) -> None:
        stages[text.split(" (")[0].split(":")[0]] = round(time.perf_counter() - t_start, 1)
        console.rule(f"[bold]{n}/6 {text}[/]  ({time.perf_counter() - t_start:.0f} s)")

    step(1, "character and motion")
    name = pick_character(console, character)
    char = load_character(name)
    h = char.humanoid
    console.print(f"{name}: {char.n_vertices:,} vertices, {len(char.faces):,} triangles, {len(char.skeleton)} bones; "
                  f"rig {h.naming}, rest {h.rest} ({len(h.joint_map)} bones play canonical joints)")
    motions, hold_out, what = _motions(console, char, motion, plan)
    out.mkdir(parents=True, exist_ok=True)    # after the checks: a refused run writes nothing
    data.mkdir(parents=True, exist_ok=True)

    step(2, f"bake ground truth ({plan.spp} spp, Mitsuba)")
    ds_path = data / f"{Path(name).stem}-{what}-{plan.spp}spp.zarr"
    with console.status("baking") as status:
        def progress(p):
            s = max(p.seconds, 1e-9)
            status.update(f"baking {p.frames_done}/{p.frames_total} frames, "
                          f"{p.rays_this_run / s / 1e6:.1f} M rays/s")
        summary = bake(char, motions, ds_path, plan.spp, progress=progress)
    console.print(f"{ds_path}: {summary.frames_total} frames ({summary.frames_baked} baked now, "
                  f"{summary.rays_per_second / 1e6:.1f} M rays/s)")

    step(3, "fit: smallest model within the error budget")
    ds = Dataset.open(ds_path)
    labels, sequence = ds.labels, ds.sequence  # each property reads the store: read once
    test = label_holdout(labels, hold_out)
    train = ~test
    x, ao = ds.features[train], ds.ao[train]
    # CV scores against the noisy training GT: independent errors add in quadrature, so a model
    # error e shows up as about sqrt(e^2 + noise^2); the budget is static's share on the same folds.
    noise = gt_noise_mae(ds.std_error[train])
    static_cv = static_cv_error(x, ao, sequence[train], labels[train])
    model_error = plan.static_share * float(np.sqrt(max(static_cv ** 2 - noise ** 2, 0.0)))
    budget = float(np.hypot(model_error, noise))
    console.print(f"training GT noise {noise:.4f} (mean abs, from the bake's standard errors); static "
                  f"AO cross-validated {static_cv:.4f}; budget: model error {plan.static_share:g} x "
                  f"static = {model_error:.4f} -> {budget:.4f} cross-validated mean abs error")
    t0 = time.perf_counter()
    regions = None
    if plan.method == "regional":
        regions = body_regions(char)
    proxy = None
    if plan.proxy:   # the proxy-sphere model joins the search, on the frames' skinning matrices
        proxy = (ProxyRig.of(char), skin_inputs(char, ds.motions())[train])
    sel = select_model(x, ao, sequence[train], budget, labels=labels[train],
                       clusters=plan.grid_clusters, dims=plan.grid_dims, regions=regions, proxy=proxy)
    for row in sel.table:
        e = row["cv_mean_abs_error"]
        shape = "proxy spheres" if row["clusters"] is None else f"K={row['clusters']:>2} D={row['dims']:>2}"
        console.print(f"  {row['method']:<9} {shape:<13} {row['bytes']:>10,} B  "
                      f"CV {'-' if e is None else f'{e:.4f}'}  {row['status']}")
    model = sel.model
    if model is None:  # say so, and go on with the most accurate candidate for the report
        best = min((r for r in sel.table if r["cv_mean_abs_error"] is not None),
                   key=lambda r: r["cv_mean_abs_error"])
        what = "the proxy-sphere model" if best["clusters"] is None else f"K={best['clusters']} D={best['dims']}"
        console.print(f"[yellow]no model in the grid meets the budget {budget:.4f}; continuing with "
                      f"the most accurate, {what}[/]")
        if best["clusters"] is None:
            model = ProxyAO(proxy[0]).fit(proxy[1], ao, groups=sequence[train])
        else:
            model = ClusteredAO(n_clusters=best["clusters"], n_dims=best["dims"]) if regions is None \
                else RegionalAO(regions, n_clusters=best["clusters"], n_dims=best["dims"])
            model.fit(x, ao, groups=sequence[train])
    else:
        what = "the proxy-sphere model" if sel.best["clusters"] is None else \
            f"{sel.best['method']} K={sel.best['clusters']} D={sel.best['dims']}"
        console.print(f"budget met by {what} (CV {sel.best['cv_mean_abs_error']:.4f} <= {budget:.4f})")
    model.meta_ = training_meta(ds_path, ds.attrs, ds.attrs["n_vertices"], train.sum(),
                                time.perf_counter() - t0,
                                f"label_holdout({hold_out!r}): the other sequences")
    model_path = out / "model.npz"
    save_model(model, model_path)
    console.print(f"{model_path}: {type(model).__name__} {model.summary()}, {model_bytes(model):,} bytes")

    step(4, "export .aoz, .glb, .glsl")
    for fmt, quant, suffix in (("aoz", "u8", ".aoz"), ("gltf", "f16", ".glb"), ("glsl", "f16", ".glsl")):
        res = export(model, out / f"model-{quant}{suffix}", fmt, quant)
        for path, size in res.files.items():
            console.print(f"  {path}: {size:,} bytes ({size / res.n_vertices:.1f} B/vertex)")

    step(5, "validate: images, metrics, stability")
    cameras = ("front", "armpit", "knee") if h.bone("LeftArm") and h.bone("LeftLeg") else ("front", "side")
    settings = Settings(hold_out=hold_out, image_frames=2, ref_frames=8,
                        image_scale=0.75, cameras=cameras,
                        bake_spps=(16, 64, 256), noise_spps=(64, 256, 1024), noise_frames=60,
                        grid_clusters=plan.grid_clusters, grid_dims=plan.grid_dims,
                        tiny_multiples=(1, 2, 4), timing_repeats=2, browser=browser)
    inputs = load_inputs(model_path, ds_path, work=out / "_work")   # the character's own scene, or the default
    limits = load_thresholds(REAL_MOTION_THRESHOLDS)
    console.print(f"thresholds: {REAL_MOTION_THRESHOLDS.name} (absolute limits from the real-motion "
                  "protocol's own figures, relative ones unchanged)")
    metrics = run_validation(inputs, out, settings, limits, command="aomitsuba demo")

    step(6, "done")
    report = out / "report.html"
    verdict = "PASS" if metrics["passed"] else "FAIL (see the report's threshold table)"
    if is_gltf(name):
        _into_users_file(console, model, char, out, ds_path, labels, test)
    total = time.perf_counter() - t_start
    console.print(f"validation {verdict}; {total:.0f} s in all")
    write_text(out / "demo.json", json.dumps(
        {"character": name, "vertices": char.n_vertices, "passed": bool(metrics["passed"]),
         "stage_start_s": stages, "total_s": round(total, 1), "cpus": os.cpu_count()},
        indent=1) + "\n")
    print(report)
    return report


def _into_users_file(console, model, char, out: Path, ds_path: Path, labels, test) -> None:
    """A glTF character's own deliverables: the AO in a copy of its file (``out/<stem>-ao.glb``,
    f16) and a viewer folder (``out/viewer``) playing the first held-out sequence."""
    glb = out / f"{Path(split_spec(char.name)[0]).stem}-ao.glb"
    n = save_into(model, char.name, glb, "f16")
    read_into(glb)
    console.print(f"the AO in a copy of your file: {glb} ({n:,} bytes)")
    rows = np.flatnonzero(test)
    first = rows[labels[rows] == labels[rows[0]]]
    try:
        res = build_viewer(model, char, ds_path, out / "viewer", "f16",
                           f"{first[0]}:{first[-1] + 1}")
    except AomitsubaError as e:   # e.g. three.js not installed: the rest of the demo stands
        console.print(f"[yellow]viewer not written: {e}[/]")
        return
    console.print(f"viewer ({res['frames']} frames of {labels[rows[0]]}): {out / 'viewer' / 'index.html'}")
