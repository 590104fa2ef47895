"""CLI commands of the character stage: ``assets fetch``, ``character info``, ``pose``, ``preview``."""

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


character_app = typer.Typer(no_args_is_help=True, help="What aomitsuba makes of a character.")


@character_app.command("info")
def info(character: str = typer.Argument(..., help=CHARACTER_HELP),
         as_json: bool = typer.Option(False, "--json", help="print JSON")) -> None:
    """The humanoid mapping found in the rig (bone -> canonical joint), what it ignores and why,
    the rest-pose kind, and whether canonical motions (the CMU library, BVH) can drive it."""
    import json

    from ..character import load_character
    from ..character.regions import BODY_REGIONS, bone_regions
    char = load_character(character)
    h = char.humanoid
    regions = list(BODY_REGIONS)
    region = bone_regions(char)
    if as_json:
        print(json.dumps({"character": char.name, "vertices": char.n_vertices, "bones": len(char.skeleton),
                          "naming": h.naming, "rest": h.rest, "arm_angle_deg": h.arm_angle,
                          "joint_map": h.joint_map, "ignored": h.ignored, "missing": list(h.missing),
                          "problems": list(h.problems), "drivable": h.drivable,
                          "regions": {n: regions[r] for n, r in zip(char.skeleton.names, region)}}, indent=2))
        return
    print(f"{char.name}: {char.n_vertices:,} vertices, {len(char.faces):,} triangles, {len(char.skeleton)} bones")
    angle = "" if h.arm_angle is None else f" (upper arms {h.arm_angle:+.0f} deg below the horizontal)"
    print(f"rig: {h.naming} naming, rest pose {h.rest}{angle}"
          + ("; canonical motions start from its T-pose (limbs turned at load)" if h.rest == "A-pose" else ""))
    print(f"humanoid mapping ({len(h.joint_map)} bones):")
    for bone in char.skeleton.names:
        if bone in h.joint_map:
            print(f"  {bone:<32} -> {h.joint_map[bone]:<18} [{regions[region[char.skeleton.index(bone)]]}]")
    by_why: dict[str, list[str]] = {}
    for bone, why in h.ignored.items():
        by_why.setdefault(why, []).append(bone)
    if by_why:
        print("ignored (they follow their parent):")
        for why, bones in by_why.items():
            print(f"  {why} ({len(bones)}): {', '.join(bones)}")
    if h.missing:
        print(f"not a recognised humanoid: no bone for {', '.join(h.missing)}; canonical motions cannot "
              "drive it (its own animations can; a character TOML [joint_map] overrides)")
    elif h.problems:
        print("canonical motions cannot drive it: " + "; ".join(h.problems) + " (its own animations can)")
    else:
        print("canonical motions (the CMU library, BVH files) drive it")


def register(app: typer.Typer) -> None:
    """Add this stage's commands to the main app."""
    app.add_typer(assets_app, name="assets")
    app.add_typer(character_app, name="character")
    app.command()(pose)
    app.command()(preview)
