"""Synthesize, bake, fit and validate one scene in one go (library calls, no shelling out).

    python scripts/validate_pipeline.py SCENE [--out DIR] [--dataset DS] [--motion M]...
        [--frames A:B:S] [--spp N] [--clusters K] [--dims D] [validate options...]

1. The scene's motions (``scenes/SCENE.toml``: the synthetic library or motion files), or
   ``--motion`` instead. Validation holds out whole sequences, so every class needs at least two
   (the synthetic library makes one per 2-4 s of a class: ``synth:1800`` gives about four).
2. Bake them (resumable: an existing, compatible dataset is resumed or reused) at the scene's
   spp (``--spp`` overrides) over ``--frames`` (default: the scene's ``bake.frames``).
3. Fit ``ClusteredAO(K, D)`` on the *training* sequences of the same hold-out split the
   validation uses, so the report's "model as given" numbers are out of sample.
4. Validate into DIR (report.html, metrics.json, screenshot.png); exit 1 when a threshold fails.

Every option after the known ones is passed to ``aomitsuba validate`` (e.g. ``--ref-spp 4096``).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from ..errors import AomitsubaError


def run(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scene", help="scene name (scenes/NAME.toml) or path")
    ap.add_argument("--out", type=Path, help="report folder (default reports/validate-SCENE)")
    ap.add_argument("--dataset", type=Path, help="dataset (default: the scene's out)")
    ap.add_argument("--motion", action="append", help="motion replacing the scene's (repeatable): "
                    "synth[:FRAMES[:SEED]], a .npz motion or a .bvh clip")
    ap.add_argument("--frames", help="A:B:S frames of every motion (default: the scene's bake.frames)")
    ap.add_argument("--spp", type=int, help="bake samples per vertex (default: the scene's)")
    ap.add_argument("--clusters", type=int, default=10)
    ap.add_argument("--dims", type=int, default=10)
    ap.add_argument("--blend", type=int, default=3)
    ap.add_argument("--test-fraction", type=float, default=0.25)
    ap.add_argument("--model-out", type=Path, help="model file (default DIR/model.npz)")
    args, validate_args = ap.parse_known_args(argv)

    from ..bake.adaptive import scene_sampling
    from ..bake.bake import bake
    from ..bake.dataset import Dataset
    from ..bake.scene import load_motion, load_scene
    from ..character import load_character
    from ..model import ClusteredAO
    from ..model.data import training_meta
    from ..model.io import model_bytes, save_model
    from ..validate.stability import holdout_split
    from . import main as cli_main

    scene = load_scene(args.scene)
    out = args.out or Path("reports") / f"validate-{scene.name}"
    ds_path = args.dataset or Path(scene.out or f"data/{scene.name}.zarr")
    character = load_character(scene.character)
    motions = ([load_motion(m, where=f"--motion {m}") for m in args.motion] if args.motion
               else scene.load_motions())
    b = scene.bake
    spp = scene_sampling(b, args.spp)
    t0 = time.perf_counter()
    ds_path.parent.mkdir(parents=True, exist_ok=True)
    summary = bake(character, motions, ds_path, spp, seed=b["seed"], frames=args.frames or b["frames"],
                   sampler=b["sampler"], replicates=b["replicates"], variant=b["variant"],
                   max_distance=b["max_distance"], ground=b["ground"], chunk_frames=b["chunk_frames"])
    print(f"bake: {summary.frames_total} frames in {ds_path} ({summary.frames_baked} baked now, "
          f"{time.perf_counter() - t0:.0f} s)", file=sys.stderr)

    ds = Dataset.open(ds_path)
    labels, sequence = ds.labels, ds.sequence
    train = ~holdout_split(labels, sequence, args.test_fraction)
    if train.all():
        raise AomitsubaError(f"{ds_path}: no class has two sequences to hold one out; bake more frames")
    t0 = time.perf_counter()
    model = ClusteredAO(n_clusters=args.clusters, n_dims=args.dims, n_blend=args.blend)
    model.fit(ds.features[train], ds.ao[train], groups=ds.sequence[train])  # ridge by sequence CV
    model.meta_ = training_meta(ds_path, ds.attrs, ds.attrs["n_vertices"], train.sum(),
                                time.perf_counter() - t0,
                                f"holdout_split(test_fraction={args.test_fraction}): training sequences")
    model_path = args.model_out or out / "model.npz"
    model_path.parent.mkdir(parents=True, exist_ok=True)
    save_model(model, model_path)
    print(f"fit: {model_path} K={args.clusters} D={args.dims} {model_bytes(model):,} bytes on "
          f"{int(train.sum())} training frames ({model.meta_['fit_seconds']:.1f} s)", file=sys.stderr)

    out.mkdir(parents=True, exist_ok=True)
    _write_readme(out, scene, ds_path, model_path, argv if argv is not None else sys.argv[1:])
    return cli_main(["validate", str(model_path), str(ds_path), "--out", str(out), "--scene", args.scene,
                     "--test-fraction", str(args.test_fraction), *validate_args])


def _write_readme(out: Path, scene, ds_path: Path, model_path: Path, argv) -> None:
    """OUT/README.md: what the folder is and the command that regenerates it (atomic write)."""
    import shlex

    from ..atomic import write_text
    cmd = "python scripts/validate_pipeline.py " + " ".join(shlex.quote(a) for a in argv)
    text = (f"# Validation report: scene {scene.name}\n\n"
            f"Open `report.html` (self-contained: `img/`, `metrics.json`, `screenshot.png` of it in headless "
            f"Chromium). Regenerate everything (bake resumes or reuses `{ds_path}`; extra bakes are cached in "
            f"`_work/`, not committed) from the repository root with\n\n```\n{cmd}\n```\n\n"
            f"The model (`{model_path}`) is fitted on the training sequences of the same hold-out split the "
            "report tests on. Thresholds and their justification: `aomitsuba/validate/thresholds.py`.\n")
    write_text(out / "README.md", text)


def main(argv=None) -> int:
    try:
        return run(argv)
    except AomitsubaError as e:
        print(f"validate_pipeline: error: {e}", file=sys.stderr)
        return 1

