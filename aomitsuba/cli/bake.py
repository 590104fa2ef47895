"""CLI commands of the bake stage: ``bake``, ``dataset info|export``, ``render``."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import List, Optional

import typer

from ..errors import AomitsubaError

dataset_app = typer.Typer(no_args_is_help=True, help="Inspect and export baked AO datasets.")

CHARACTER_HELP = ("makehuman (needs `aomitsuba assets fetch`), procedural (built in), a character "
                  ".toml, or a skinned glTF model.glb[#SCENE]")
MOTION_HELP = ("a .npz motion, a .bvh clip, synth[:FRAMES[:SEED]] (the synthetic library), "
               "cmu[:FPS] (the shipped CMU real-motion library) or a glTF file's own animations "
               "model.glb[:ANIM,...]")


def bake_command(
        character: str = typer.Option(..., help=CHARACTER_HELP),
        motion: List[str] = typer.Option(..., help=MOTION_HELP + "; repeat for more"),
        out: Path = typer.Option(..., help="dataset directory (zarr v3); rerun to resume, add "
                                           "--motion to extend"),
        spp: Optional[int] = typer.Option(None, help="AO samples per vertex (a multiple of --replicates)"),
        target_error: Optional[float] = typer.Option(None, help="instead of --spp: adaptive sampling "
                                                     "to this per-vertex standard error (bake.adaptive)"),
        min_spp: int = typer.Option(64, help="with --target-error: the pilot's and the fewest samples"),
        max_spp: int = typer.Option(8192, help="with --target-error: the most samples a vertex gets"),
        frames: Optional[str] = typer.Option(None, help="A:B:S frames of every motion (default all)"),
        seed: int = typer.Option(0, help="random seed"),
        sampler: str = typer.Option("sobol", help="sobol (Owen-scrambled) or independent"),
        replicates: int = typer.Option(4, help="independent replicates behind the standard error"),
        variant: Optional[str] = typer.Option(None, help="Mitsuba variant (default: cuda_ad_rgb "
                                                         "with a GPU, else llvm_ad_rgb)"),
        max_distance: float = typer.Option(math.inf, help="max occluder distance (m)"),
        ground: bool = typer.Option(False, help="add an occluding ground plane at the soles (features "
                                                "then carry the root height)"),
        chunk_frames: int = typer.Option(16, help="frames per chunk (fixed at creation)"),
        workers: Optional[int] = typer.Option(None, help="bake on a local Dask cluster of N "
                                                         "worker processes"),
        scheduler: Optional[str] = typer.Option(None, help="bake on the Dask cluster at "
                                                           "tcp://HOST:PORT (docs/distributed.md)"),
        retries: int = typer.Option(2, help="with --workers/--scheduler: retries of a failed chunk"),
) -> None:
    """Bake per-vertex ground-truth AO into a resumable dataset (optionally on Dask)."""
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    from ..atomic import refuse_overwrite
    from ..bake.adaptive import sampling
    from ..bake.bake import bake
    from ..bake.dataset import check_chunk_frames
    from ..bake.sampling import check_seed, check_settings
    from ..bake.scene import load_motion
    from ..character import load_character
    from .inputs import character_files, motion_files
    refuse_overwrite([out], [*character_files(character), *(f for m in motion for f in motion_files(m))])
    samples = sampling(spp, target_error, min_spp, max_spp)
    # the settings' ranges before anything is loaded (bake() checks them all again)
    check_seed(seed), check_chunk_frames(chunk_frames)
    if spp is not None:
        check_settings(spp, sampler, replicates)
    char = load_character(character)
    motions = [load_motion(m, where=f"--motion {m}") for m in motion]
    console = Console(stderr=True)
    columns = (TextColumn("bake"), BarColumn(), TextColumn("{task.completed}/{task.total} frames"),
               TextColumn("{task.fields[fps]:.2f} frames/s"), TextColumn("{task.fields[rps]:.1f} Mrays/s"),
               TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn())
    bar = Progress(*columns, console=console)
    task = None

    def progress(p):  # first called once the dataset is planned (frames_this_run == 0)
        nonlocal task
        if task is None:
            bar.start()
            task = bar.add_task("bake", total=p.frames_total, completed=p.frames_done, fps=0.0, rps=0.0)
        s = max(p.seconds, 1e-9)
        bar.update(task, completed=p.frames_done, fps=p.frames_this_run / s,
                   rps=p.rays_this_run / s / 1e6)

    options = dict(seed=seed, frames=frames, sampler=sampler, replicates=replicates, variant=variant,
                   max_distance=max_distance, ground=ground, chunk_frames=chunk_frames, progress=progress)
    try:
        if workers is None and scheduler is None:
            summary = bake(char, motions, out, samples, **options)
        else:
            from ..bake.distributed import connect, distributed_bake
            with connect(workers, scheduler) as client:
                summary = distributed_bake(char, motions, out, samples, client=client, retries=retries,
                                           **options)
    finally:
        bar.stop()
    if summary.corrupt_chunks:
        typer.echo(f"{out}: {len(summary.corrupt_chunks)} finished chunk(s) failed their checksums "
                   f"({', '.join(map(str, summary.corrupt_chunks[:8]))}); baked them again")
    if summary.frames_baked:
        typer.echo(f"baked {summary.frames_baked} frames ({summary.chunks_baked} chunks) in "
                   f"{summary.seconds:.1f} s: {summary.seconds_per_frame:.3f} s/frame, "
                   f"{summary.rays_per_second / 1e6:.1f} M rays/s"
                   + (f" on {summary.workers} Dask workers" if hasattr(summary, "workers") else ""))
    else:
        typer.echo("nothing to bake: every chunk is finished")
    from ..bake.dataset import Dataset
    info = Dataset.open(out).info()
    typer.echo(f"{out}: {info['frames']}/{info['planned_frames']} frames, {info['vertices']} vertices, "
               + (f"{info['spp']} spp" if info.get("target_error") is None else
                  f"adaptive to {info['target_error']} (mean {info['samples'].get('mean_spp', 0):.0f} spp)")
               + f" ({info['sampler']}), character {info['character']} "
               f"({info['character_hash']}), classes " +
               ", ".join(f"{k} {v}" for k, v in info["classes"].items()))
    failed = getattr(summary, "failed", {})
    if failed:
        for c, why in failed.items():
            typer.echo(f"chunk {c} failed (after retries): {why}", err=True)
        typer.echo(f"{len(failed)} chunks failed (finished chunks are kept; rerun to retry them)",
                   err=True)
        raise typer.Exit(1)


@dataset_app.command("info")
def dataset_info(ds: Path = typer.Argument(..., help="dataset directory"),
                 as_json: bool = typer.Option(False, "--json", help="print JSON")) -> None:
    """Describe a baked dataset."""
    from ..bake.dataset import Dataset
    d = Dataset.open(ds)
    d.require_intact()
    info = d.info()
    if as_json:
        typer.echo(json.dumps(info))
        return
    for key in ("frames", "planned_frames", "vertices", "character", "character_hash", "spp",
                "sampler", "replicates", "seed", "variant", "epsilon", "max_distance", "ground",
                "chunks_done", "chunks", "feature_dim", "ao_dtype"):
        typer.echo(f"{key:>15}: {info[key]}")
    if info.get("target_error") is not None:
        smp = info.get("samples") or {}
        typer.echo(f"{'adaptive':>15}: target std error {info['target_error']}, {info['min_spp']}.."
                   f"{info['max_spp']} spp per vertex" + (
                       f"; mean {smp['mean_spp']:.0f} spp, by spp " + ", ".join(
                           f"{k} {v:.1%}" for k, v in smp["share_by_spp"].items()) if smp else ""))
    typer.echo(f"{'classes':>15}: " + ", ".join(f"{k} {v}" for k, v in info["classes"].items()))
    for m in info["motions"]:
        typer.echo(f"{'motion':>15}: {m['source']} frames {m['frames']} ({m['count']} at {m['offset']})")


@dataset_app.command("export")
def dataset_export(ds: Path = typer.Argument(..., help="dataset directory"),
                   out: Path = typer.Option(..., help="output .npz")) -> None:
    """Write the finished frames as a plain .npz (ao, std_error, features, frame_index, labels, ...)."""
    from ..atomic import refuse_overwrite
    from ..bake.dataset import Dataset
    refuse_overwrite([out], [ds])
    d = Dataset.open(ds)
    d.require_intact()
    d.export_npz(out)
    typer.echo(f"wrote {out}: {int(d.done_mask().sum())} frames x {d.attrs['n_vertices']} vertices")


@dataset_app.command("verify")
def dataset_verify(ds: Path = typer.Argument(..., help="dataset directory")) -> None:
    """Check every finished chunk against its checksums (exit 1 naming the bad ones)."""
    from ..bake.chunks import DIGEST_KEY
    from ..bake.dataset import Dataset
    d = Dataset.open(ds)   # attributes: their checksum
    d.require_intact()     # chunks: checksums, identities, markers, lost markers
    pending = d.pending_chunks()
    typer.echo(f"{ds}: {sum(d.chunk_done(c) for c in range(d.n_chunks))} finished chunks intact "
               f"({int(d.done_mask().sum())} frames)"
               + (f"; {len(pending)} unfinished (rerun the bake to finish them)" if pending else "")
               + ("" if DIGEST_KEY in d.attrs else "; no attribute checksum (baked before it existed)"))


@dataset_app.command("upgrade")
def dataset_upgrade(ds: Path = typer.Argument(..., help="dataset directory")) -> None:
    """Rewrite a dataset's pose features in the current feature version (no rays traced)."""
    from ..bake.dataset import Dataset
    from ..motion.features import FEATURE_VERSION
    d = Dataset.open(ds, "r+")
    was = d.attrs.get("feature_version")
    if d.upgrade_features():
        typer.echo(f"{ds}: features rewritten from version {was} to {FEATURE_VERSION} "
                   f"({d.attrs['feature_dim']} per frame)")
    else:
        typer.echo(f"{ds}: features already at version {FEATURE_VERSION}")


def render_command(
        character: str = typer.Option(..., help=CHARACTER_HELP),
        motion: str = typer.Option(..., help=MOTION_HELP),
        frame: int = typer.Option(..., help="frame of the motion (0-based)"),
        camera: str = typer.Option(..., help="camera name from the scene file"),
        spp: int = typer.Option(..., help="AO samples per pixel"),
        out: Path = typer.Option(..., help="output .exr (a .png preview is written beside it)"),
        scene: Optional[str] = typer.Option(None, help="scene name or .toml path holding the "
                                                       "cameras (default: the character's)"),
        seed: int = typer.Option(0, help="random seed"),
        variant: Optional[str] = typer.Option(None, help="Mitsuba variant"),
        max_distance: float = typer.Option(math.inf, help="max occluder distance (m)"),
) -> None:
    """Render a reference per-pixel AO image of the posed character (EXR: Y = AO, NaN and A = 0
    on the background)."""
    from ..atomic import refuse_overwrite
    from ..bake.image import render_ao_image, write_ao_exr, write_ao_png
    from ..bake.scene import character_scene, load_motion, load_scene
    from ..character import load_character
    from ..character.gltf_file import is_gltf
    from .inputs import character_files, motion_files
    if out.suffix.lower() != ".exr":
        raise AomitsubaError(f"{out}: --out must end in .exr")
    refuse_overwrite([out, out.with_suffix(".png")], [*character_files(character), *motion_files(motion)])
    from ..bake.sampling import MAX_SPP, check_seed
    check_seed(seed)
    if not 1 <= spp <= MAX_SPP:
        raise AomitsubaError(f"--spp must be in [1, {MAX_SPP}], got {spp}")
    char = load_character(character)
    m = load_motion(motion, where=f"--motion {motion}")
    sc = character_scene(char) if scene is None and is_gltf(character) else load_scene(scene or character)
    spec = sc.camera(camera)
    img, se = render_ao_image(char, m, frame, spec, spp, seed, max_distance, variant)
    write_ao_exr(out, img, se)
    png = write_ao_png(out.with_suffix(".png"), img)
    import numpy as np
    fg = np.isfinite(img)
    typer.echo(f"wrote {out} and {png}: {img.shape[1]}x{img.shape[0]}, {int(fg.sum())} character "
               f"pixels, mean AO {float(np.nanmean(img)) if fg.any() else float('nan'):.3f}")


def register(app: typer.Typer) -> None:
    """Add this stage's commands to the main app."""
    app.command("bake")(bake_command)
    app.command("render")(render_command)
    app.add_typer(dataset_app, name="dataset")
