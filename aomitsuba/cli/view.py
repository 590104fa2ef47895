"""CLI command of the web viewer: ``aomitsuba view``."""

from __future__ import annotations

from pathlib import Path

import typer


def view(model_path: Path = typer.Argument(..., metavar="MODEL", help="model file (.npz or .aoz)"),
         motion: Path = typer.Option(..., "--motion", help="bake dataset (zarr: with ground truth) or motion .npz"),
         out: Path = typer.Option(..., "--out", help="folder to write (index.html + assets)"),
         character: str = typer.Option(None, "--character", help="character (default: the model's)"),
         quantize: str = typer.Option("f16", "--quantize", help="coefficients in the .glb: f32|f16|u8"),
         frames: str = typer.Option(None, "--frames", help="rows A:B:S of the motion (default: its first sequence)"),
         ) -> None:
    """Write a static web viewer (WebGL2, three.js) playing MOTION with the model's AO."""
    from ..atomic import refuse_overwrite
    from ..character import load_recorded_character
    from ..errors import AomitsubaError
    from ..export import load_model_file
    from ..export.viewer import build_viewer
    from .inputs import character_files

    refuse_overwrite([], [model_path, motion, *character_files(character)], replaces=[out])
    model = load_model_file(model_path)
    meta = getattr(model, "meta_", {}) or {}
    name = character or meta.get("character")
    if not name:
        raise AomitsubaError(f"{model_path}: the model does not record its character; pass --character")
    ch = load_recorded_character(name, meta.get("character_hash"), model_path, "the model was fitted on")
    res = build_viewer(model, ch, motion, out, quantize, frames)
    size = sum(res["files"].values())
    print(f"{out}: {len(res['files'])} files, {size:,} bytes ({res['kind']} model, {quantize}, "
          f"{res['frames']} frames{', with ground truth' if res['view_motion'].gt is not None else ''})")
    print(f"open {out / 'index.html'} (file:// works; no server needed)")


def register(app: typer.Typer) -> None:
    """Add this stage's command to the main app."""
    app.command("view")(view)
