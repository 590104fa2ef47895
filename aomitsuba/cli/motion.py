"""CLI commands of the motion stage: `aomitsuba motion synth|mocap|cmu|import|clear-arms|info`."""

from __future__ import annotations

import json
import warnings
from pathlib import Path
from typing import List, Optional

import typer

from ..errors import AomitsubaError

motion_app = typer.Typer(no_args_is_help=True, help="Create, import and inspect motions.")


@motion_app.command("synth")
def synth(out: Path = typer.Option(..., "--out", help="motion file to write (.npz)"),
          frames: int = typer.Option(4130, help="total frames, split evenly over the classes"),
          seed: int = typer.Option(0, help="random seed"),
          classes: str = typer.Option("walk,run,skip,reach,crouch", help="comma-separated classes")):
    """Write the seeded synthetic motion library."""
    from ..motion.synth import synthesize
    motion = synthesize(frames, seed, tuple(c.strip() for c in classes.split(",") if c.strip()))
    motion.save(out)
    _summary(motion, out)


@motion_app.command("mocap")
def mocap(out: Path = typer.Option(..., "--out", help="motion file to write (.npz)"),
          clips: str = typer.Option("all", help="comma-separated DeepMimic clips, or all"),
          fps: float = typer.Option(15.0, help="resample each clip to about this rate")):
    """Write real mocap (the DeepMimic clips, one sequence each); needs `assets fetch --mocap`."""
    from ..motion.deepmimic import CLIPS, mocap_library
    names = CLIPS if clips == "all" else tuple(c.strip() for c in clips.split(",") if c.strip())
    motion = mocap_library(names, fps)
    motion.save(out)
    _summary(motion, out)


@motion_app.command("cmu")
def cmu(out: Path = typer.Option(..., "--out", help="motion file to write (.npz)"),
        subjects: str = typer.Option(None, help="comma-separated CMU subjects (1,3,5,6,7); default all"),
        clips: str = typer.Option(None, help="comma-separated clips, e.g. 005_02,007_03; default all"),
        fps: float = typer.Option(30.0, help="resample each clip to about this rate (<= 30)")):
    """Write the shipped CMU real-motion library (50 clips), one sequence per clip, labelled class:sSUBJECT."""
    from ..motion.cmu import CREDIT, cmu_library
    motion = cmu_library(subjects, clips, fps)
    motion.save(out)
    _summary(motion, out)
    typer.echo(CREDIT)


@motion_app.command("import")
def import_bvh(bvh: Path = typer.Argument(..., help="BVH file, a DeepMimic clip (JSON), or a glTF "
                                                   "file (.glb/.gltf[#SCENE]: its own animations)"),
               out: Path = typer.Option(..., "--out", help="motion file to write (.npz)"),
               character: str = typer.Option(None, help="check the motion drives this character "
                                                        "(makehuman, procedural, a character TOML or "
                                                        "a glTF humanoid: its rig is recognised)"),
               joint_map: Path = typer.Option(None, "--joint-map",
                                              help="JSON/TOML {bvh_name: rig_name} for names the "
                                                   "built-in maps (CMU, Character Creator) lack"),
               tpose: str = typer.Option(None, "--tpose", metavar="FILE.bvh[:FRAME]",
                                         help="T-pose reference frame of this skeleton (default: "
                                              "built-in for Character Creator, else the zero pose)"),
               keep_tpose: bool = typer.Option(False, "--keep-tpose",
                                               help="keep leading frames that are the T-pose itself"),
               label: str = typer.Option("mocap", help="motion class of every frame"),
               animation: Optional[List[str]] = typer.Option(
                   None, help="glTF: import only this animation (repeat for more; default all, "
                              "one sequence each, labelled by name)"),
               fps: float = typer.Option(30.0, help="glTF: sample the animations at this rate")):
    """Convert a BVH file (or a DeepMimic clip, told apart by its leading "{"), or a glTF file's
    animations (native motions in its own joints), to a motion."""
    import numpy as np

    from ..atomic import refuse_overwrite
    from ..character.gltf_file import is_gltf
    if is_gltf(bvh):
        return _import_gltf(bvh, out, animation, fps, [joint_map, tpose, character])
    tpose_file = tpose.rsplit(":", 1)[0] if tpose and ":" in tpose else tpose
    refuse_overwrite([out], [bvh, joint_map, tpose_file])

    from ..motion.bvh import read_bvh
    from ..motion.deepmimic import read_deepmimic
    from ..motion.transfer import bvh_to_motion, leading_tpose_frames
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        if _is_json(bvh):
            if joint_map is not None or tpose is not None:
                raise AomitsubaError(f"{bvh}: a DeepMimic clip has fixed joints and T-pose; "
                                     "drop --joint-map/--tpose")
            motion = read_deepmimic(bvh, label)
        else:
            motion = bvh_to_motion(read_bvh(bvh), joint_map, label=label,
                                   tpose="auto" if tpose is None else tpose)
            skip = 0 if keep_tpose else leading_tpose_frames(motion)
            if 0 < skip < motion.n_frames:  # a clip that is all T-pose stays as it is
                typer.echo(f"dropped {skip} leading T-pose frame(s) (--keep-tpose keeps them)", err=True)
                motion = motion.subset(slice(skip, None))
    for w in caught:
        typer.echo(f"aomitsuba: warning: {w.message}", err=True)
    if character is not None:
        from ..character import load_character
        from ..motion.retarget import check_drivable, local_rotations
        rig = load_character(character)
        check_drivable(rig)   # a rig whose legs or arms no bone plays is refused, not left still
        played = set(rig.humanoid.joint_map.values())
        missing = [n for n in motion.joints if n not in played]
        if missing:
            typer.echo(f"aomitsuba: note: no bone of {character} plays {', '.join(missing)}; "
                       "their turn passes to the bones below", err=True)
        if not np.isfinite(local_rotations(rig, motion)).all():
            raise AomitsubaError(f"{bvh}: retargeting onto {character} gives non-finite rotations")
    motion.save(out)
    _summary(motion, out)


@motion_app.command("clear-arms")
def clear_arms_cmd(motion_file: Path = typer.Argument(..., help="canonical motion file (.npz)"),
                   character: str = typer.Option(..., help="the character whose body the arms must clear"),
                   out: Path = typer.Option(..., "--out", help="motion file to write (.npz)"),
                   step: float = typer.Option(2.0, help="angle grid step (degrees)"),
                   max_angle: float = typer.Option(30.0, "--max-angle", help="largest extra abduction (degrees)"),
                   stride: int = typer.Option(3, help="search every STRIDE-th frame of each sequence"),
                   smooth: float = typer.Option(0.2, help="widen and smooth the angles over this many seconds")):
    """Turn the arms outwards by the smallest angle that keeps them out of the character's torso
    and thighs (retargeting a narrow actor onto a wider character); write the edited motion."""
    import numpy as np

    from ..atomic import refuse_overwrite
    from ..character import load_character
    from ..motion import Motion
    from ..motion.clearance import clear_arms
    refuse_overwrite([out], [motion_file])
    motion = Motion.load(motion_file)
    rig = load_character(character)
    cleared, angles = clear_arms(rig, motion, step=step, max_angle=max_angle, stride=stride,
                                 smooth=smooth, log=lambda s: typer.echo(s, err=True))
    cleared.save(out)
    deg = np.degrees(angles)
    moved = (deg > 0).any(axis=1)
    typer.echo(f"arms turned out in {moved.mean():.0%} of frames: mean {deg[moved].mean() if moved.any() else 0:.1f} "
               f"deg where turned, max {deg.max():.1f} deg (left, right mean {deg[:, 0].mean():.1f}, "
               f"{deg[:, 1].mean():.1f})")
    _summary(cleared, out)


@motion_app.command("info")
def info(motion_file: Path = typer.Argument(..., help="motion file (.npz) or BVH file"),
         as_json: bool = typer.Option(False, "--json", help="print JSON")):
    """Describe a motion file, or how a BVH file imports (naming, joint map, T-pose reference)."""
    if motion_file.suffix.lower() == ".bvh":
        return _bvh_info(motion_file, as_json)
    from ..motion import Motion
    motion = Motion.load(motion_file)
    if as_json:
        typer.echo(json.dumps({"frames": motion.n_frames, "fps": float(motion.fps),
                               "classes": motion.classes(), "joints": list(motion.joints),
                               "source": motion.source}))
        return
    from rich.console import Console
    from rich.table import Table
    table = Table(title=str(motion_file))
    table.add_column("class")
    table.add_column("frames", justify="right")
    table.add_column("sequences", justify="right")
    for name, count in motion.classes().items():
        table.add_row(name, str(count), str(len(set(motion.sequence[motion.labels == name]))))
    console = Console()
    console.print(table)
    console.print(f"{motion.n_frames} frames at {motion.fps:g} fps, {len(motion.joints)} joints, "
                  f"leg length {motion.leg_length:g}, source: {motion.source}")


def _import_gltf(path: Path, out: Path, animations, fps: float, unused) -> None:
    from ..atomic import refuse_overwrite
    from ..character.gltf_file import split_spec
    from ..motion.gltf import gltf_motion
    if any(u is not None for u in unused):
        raise AomitsubaError(f"{path}: a glTF file's animations drive its own skeleton; drop "
                             "--joint-map/--tpose/--character")
    refuse_overwrite([out], [split_spec(path)[0]])
    motion = gltf_motion(path, animations or None, fps)
    motion.save(out)
    _summary(motion, out)


def _bvh_info(path: Path, as_json: bool) -> None:
    from ..motion.bvh import read_bvh
    from ..motion.jointmap import naming_of
    from ..motion.transfer import BUILTIN_TPOSES, resolve_mapping
    bvh = read_bvh(path)
    mapping, what = resolve_mapping(bvh)
    naming = naming_of(bvh.names)
    ignored = [n for n in bvh.names if n not in mapping]
    tpose = BUILTIN_TPOSES[naming][1] if naming in BUILTIN_TPOSES else "the zero pose (all channels 0)"
    data = {"frames": bvh.n_frames, "fps": 1.0 / bvh.frame_time, "joints": len(bvh.names),
            "root": bvh.names[0], "naming": naming, "joint_map": what, "mapped": mapping,
            "ignored": ignored, "tpose": tpose}
    if as_json:
        typer.echo(json.dumps(data))
        return
    from rich.console import Console
    from rich.table import Table
    table = Table(title=f"{path}: {what}")
    table.add_column("BVH joint")
    table.add_column("canonical joint")
    for src, dst in mapping.items():
        table.add_row(src, dst)
    console = Console()
    console.print(table)
    console.print(f"{bvh.n_frames} frames at {1.0 / bvh.frame_time:g} fps, {len(bvh.names)} joints "
                  f"(root {bvh.names[0]}); {len(mapping)} mapped, {len(ignored)} ignored "
                  f"(helpers and joints without a canonical bone: {', '.join(ignored)}); "
                  f"T-pose reference: {tpose}")


def _is_json(path: Path) -> bool:
    from ..bounded import open_regular
    try:
        with open_regular(path, limit=None) as f:   # a FIFO is not opened blocking
            return f.read(4096).lstrip()[:1] == b"{"
    except (AomitsubaError, OSError):
        return False  # the BVH reader reports the missing file, the FIFO, the device


def _summary(motion, out: Path) -> None:
    classes = ", ".join(f"{k} {v}" for k, v in motion.classes().items())
    typer.echo(f"wrote {out}: {motion.n_frames} frames at {motion.fps:g} fps ({classes})")


def register(app: typer.Typer) -> None:
    """Add this stage's commands to the main app."""
    app.add_typer(motion_app, name="motion")
