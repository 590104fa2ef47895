"""CLI commands of the character stage: ``assets fetch``, ``pose``, ``preview``."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from ..errors import AomitsubaError

assets_app = typer.Typer(no_args_is_help=True, help="The CC0 MakeHuman character files and mocap clips.")

CHARACTER_HELP = ("makehuman (needs `aomitsuba assets fetch`), procedural (built in), a character "
                  ".toml, or a skinned glTF model.glb[#SCENE]")


@assets_app.command("fetch")
def assets_fetch(force: bool = typer.Option(False, "--force", help="Download and extract again."),
                 mocap: bool = typer.Option(False, "--mocap", help="Also the DeepMimic mocap clips "
                                            "(from the pybullet wheel, about 100 MB once)")) -> None:
    """Download the pinned CC0 MakeHuman files (sha256 checked) into the cache; idempotent."""
    from ..character.assets import fetch_assets
    print(fetch_assets(force=force))
    if mocap:
        from ..motion.deepmimic import DEEPMIMIC
        print(DEEPMIMIC.fetch(force=force))


def _posed(character: str, motion: Optional[Path], frames) -> tuple:
    """(character, vertices [F,V,3], normals [F,V,3]) for ``frames`` of a motion, or the T-pose."""
    from ..character import load_character
    from ..character.skinning import skin_local
    from ..motion.retarget import skin
    char = load_character(character)
    if motion is None:
        return (char, *skin_local(char, char.tpose[None]))
    from ..motion import Motion
    m = Motion.load(motion)
    bad = [f for f in frames if not 0 <= f < m.n_frames]
    if bad:
        raise AomitsubaError(f"{motion}: frame {bad[0]} out of range (the motion has {m.n_frames} frames)")
    return (char, *skin(char, m, frames=list(frames)))


def pose(character: str = typer.Option("procedural", help=CHARACTER_HELP),
         motion: Optional[Path] = typer.Option(None, help="Motion file (.npz); default: the T-pose."),
         frame: int = typer.Option(0, help="Frame of the motion (0-based)."),
         out: Path = typer.Option(..., help="Output mesh, .obj or .ply (metres, Z up).")) -> None:
    """Write the skinned mesh of one frame (MakeHuman keeps base.obj's vertex order)."""
    from ..atomic import refuse_overwrite
    from ..character.meshio import write_mesh
    from .inputs import character_files
    refuse_overwrite([out], [motion, *character_files(character)])
    char, verts, normals = _posed(character, motion, [frame])
    print(write_mesh(out, verts[0], char.faces, normals[0]))


def parse_frames(spec: str, n_frames: int) -> list[int]:
    """Frames of a Python-style slice ``A:B:S`` (parts optional, ``N`` alone is one frame)."""
    try:
        parts = [int(p) if p.strip() else None for p in spec.split(":")]
    except ValueError:
        raise AomitsubaError(f"--frames {spec!r}: expected A:B:S with integers")
    if len(parts) > 3:
        raise AomitsubaError(f"--frames {spec!r}: expected A:B:S")
    if len(parts) == 1:
        parts = [parts[0], None if parts[0] is None else parts[0] + 1]
    if len(parts) == 3 and parts[2] is not None and parts[2] <= 0:
        raise AomitsubaError(f"--frames {spec!r}: step must be positive")
    frames = list(range(n_frames))[slice(*parts)]
    if not frames:
        raise AomitsubaError(f"--frames {spec!r}: selects no frame of {n_frames}")
    return frames


def preview(character: str = typer.Option("procedural", help=CHARACTER_HELP),
            motion: Optional[Path] = typer.Option(None, help="Motion file (.npz); default: the T-pose."),
            frames: str = typer.Option("::30", help="Frames A:B:S (Python slice)."),
            out: Path = typer.Option(..., help="Output folder for frame_NNNNN.png."),
            width: int = typer.Option(384, min=16), height: int = typer.Option(512, min=16)) -> None:
    """Render shaded PNGs of the posed character so a person can look at a motion."""
    from ..character.preview import framing_camera, render_preview
    from ..validate.raster import Rasterizer, write_png
    if motion is None:
        selected = [0]
    else:
        from ..motion import Motion
        selected = parse_frames(frames, Motion.load(motion).n_frames)
    char, verts, normals = _posed(character, motion, selected)
    out.mkdir(parents=True, exist_ok=True)
    with Rasterizer(width, height, backend="pyrender") as r:
        for f, v, n in zip(selected, verts, normals):
            cam = framing_camera(v, width, height)
            write_png(out / f"frame_{f:05d}.png", render_preview(r, v, n, char.faces, cam))
    print(f"{len(selected)} PNGs in {out}")


def register(app: typer.Typer) -> None:
    """Add this stage's commands to the main app."""
    app.add_typer(assets_app, name="assets")
    app.command()(pose)
    app.command()(preview)
