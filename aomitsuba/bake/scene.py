"""Scene files (``aomitsuba/scenes/*.toml``): character, motions, bake settings and cameras.

::

    name = "procedural"
    character = "procedural"            # a name for aomitsuba.character.load_character
    out = "data/procedural.zarr"        # default dataset (relative to the working directory)

    [[motions]]                         # one table per motion, any of:
    synth = { frames = 300, seed = 0 }  #   the synthetic library (motion.synth.synthesize)
    # file = "walk.npz"                 #   a saved Motion (relative to this file)
    # bvh = "walk.bvh"                  #   a BVH clip (motion.bvh), optional label, joint_map
    # gltf = "model.glb"                #   its own animations (motion.gltf), optional animations, fps

    [bake]                              # all optional; defaults: bake.bake.DEFAULT_BAKE
    spp = 64                            # or target_error = 0.004 (adaptive; min_spp, max_spp)
    frames = "0:300:1"                  # A:B:S applied to every motion

    [cameras.armpit]                    # relative to the posed character, per frame:
    target = "LeftArm"                  #   a bone's head, a list of bones (mean), or "bbox"
    offset = [0.0, 0.0, -0.08]          #   m, added to the target, in the heading frame
    direction = [1.0, -0.3, -0.3]       #   target -> eye, in the heading frame
    distance = 0.7                      #   m
    fov = 40.0                          #   vertical, degrees
    width = 256                         #   pixels (height likewise)

The heading frame turns with the character: its axes are the world's rotated about +Z by the
root's heading (:func:`aomitsuba.motion.rotation.yaw_about_z` of the Hips rotation), so
``direction = [0, -1, 0]`` always looks at the character's front (characters face -Y).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..bounded import read_text
from ..camera import Camera
from ..character.kinematics import forward_kinematics
from ..errors import AomitsubaError, file_error
from ..motion import Motion, retarget
from ..motion.bvh import read_bvh
from ..motion.cmu import cmu_library
from ..motion.gltf import DEFAULT_FPS, gltf_motion
from ..motion.retarget import skin
from ..motion.rotation import axis_rotation, yaw_about_z
from ..motion.synth import synthesize
from ..motion.transfer import bvh_to_motion
from ..tomlfile import read_toml
from .bake import DEFAULT_BAKE

SCENES_DIR = Path(__file__).resolve().parents[1] / "scenes"   # package data: works installed
_TOP_KEYS = {"name", "character", "out", "motions", "bake", "cameras", "description"}
_CAMERA_KEYS = {"target", "offset", "direction", "distance", "fov", "width", "height", "up"}


@dataclass(frozen=True)
class CameraSpec:
    """A camera described relative to the posed character (see the module docstring)."""

    name: str
    target: tuple[str, ...]          # bone names, or ("bbox",)
    direction: tuple[float, float, float]
    distance: float
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    fov_deg: float = 35.0
    width: int = 256
    height: int = 256
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)

    def resolve(self, character, motion, frame: int, vertices: np.ndarray | None = None) -> Camera:
        """The world camera for ``motion`` frame ``frame`` (``vertices`` [V,3]: the posed skin,
        needed for the "bbox" target; computed when omitted)."""
        if not 0 <= frame < motion.n_frames:
            raise AomitsubaError(f"frame {frame} out of range (motion {motion.source!r} has "
                                 f"{motion.n_frames} frames)")
        m = motion.subset([frame])
        if "Hips" in m.joints:
            yaw = float(np.asarray(yaw_about_z(m.rotations[:, m.joints.index("Hips")].astype(np.float64))).ravel()[0])
        else:
            yaw = 0.0
        heading = np.asarray(axis_rotation("Z", np.array([yaw])))[0]
        if self.target == ("bbox",):
            if vertices is None:
                vertices = skin(character, m)[0][0]
            target = 0.5 * (np.min(vertices, 0) + np.max(vertices, 0))
        else:
            names = character.skeleton.names
            # a bone of the rig, or a canonical joint that one of its bones plays
            bones = [b if b in names else character.humanoid.bone(b) for b in self.target]
            missing = [t for t, b in zip(self.target, bones) if b is None]
            if missing:
                raise AomitsubaError(f"camera {self.name!r}: character {character.name!r} has no "
                                     f"bone {', '.join(missing)}")
            g = forward_kinematics(character.skeleton, *retarget.pose(character, m))[0]
            target = np.mean([g[names.index(b), :3, 3] for b in bones], axis=0)
        target = target + heading @ np.asarray(self.offset, float)
        d = heading @ np.asarray(self.direction, float)
        eye = target + self.distance * d / np.linalg.norm(d)
        return Camera(self.name, tuple(map(float, eye)), tuple(map(float, target)), self.up,
                      self.fov_deg, self.width, self.height)


@dataclass(frozen=True)
class Scene:
    """A parsed, validated scene file."""

    name: str
    path: Path
    character: str
    motions: tuple[dict, ...]
    bake: dict
    cameras: dict[str, CameraSpec] = field(default_factory=dict)
    out: str | None = None

    def load_motions(self) -> list:
        """The scene's motions as :class:`~aomitsuba.motion.Motion` objects."""
        return [load_motion(m, self.path.parent, where=f"{self.path}: motion {i}")
                for i, m in enumerate(self.motions)]

    def camera(self, name: str) -> CameraSpec:
        if name not in self.cameras:
            raise file_error(self.path, f"no camera {name!r} (have {', '.join(self.cameras) or 'none'})")
        return self.cameras[name]


def character_scene(character) -> Scene:
    """The scene of a character that has no scene file (a user's glTF): its whole body from the
    front, the side and three-quarters ("bbox" cameras as in ``procedural.toml``), at twice its
    rest height (the built-in scenes' 3.4 m for a 1.7 m body); a recognised humanoid also the
    ``armpit`` and ``knee`` close-ups of ``makehuman.toml`` (targets by canonical joint, distances
    scaled by its height over 1.7 m)."""
    height = float(np.ptp(np.asarray(character.vertices)[:, 2])) or 1.0
    views = {"front": (0.0, -1.0, 0.08), "side": (1.0, 0.0, 0.08), "three_quarter": (0.7, -0.7, 0.25)}
    cameras = {n: CameraSpec(n, ("bbox",), d, 2.0 * height, width=256, height=384) for n, d in views.items()}
    h = character.humanoid   # a humanoid also gets the close-ups of makehuman.toml, scaled to its height
    if h.bone("LeftArm") and h.bone("LeftLeg"):
        k = height / 1.7
        cameras["armpit"] = CameraSpec("armpit", ("LeftArm",), (0.45, -1.0, -0.35), 0.55 * k,
                                       (-0.03 * k, 0.0, -0.12 * k), 40.0)
        cameras["knee"] = CameraSpec("knee", ("LeftLeg",), (0.35, 1.0, 0.15), 0.7 * k, fov_deg=40.0)
    return Scene(Path(character.name).stem, Path(character.name), character.name, (), dict(DEFAULT_BAKE), cameras)


def scene_path(name_or_path) -> Path:
    """``aomitsuba/scenes/<name>.toml`` for a bare name, else the path itself."""
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists() or len(p.parts) > 1:
        return p
    return SCENES_DIR / f"{name_or_path}.toml"


def load_scene(name_or_path) -> Scene:
    """Read and validate a scene file by name ("makehuman", "procedural") or path."""
    path = scene_path(name_or_path)
    if not path.exists():
        known = sorted(p.stem for p in SCENES_DIR.glob("*.toml"))
        raise file_error(path, f"no such scene file (known scenes: {', '.join(known)})")
    text = read_text(path, "scene file")   # a folder, FIFO or device is refused, never read
    data = read_toml(path, text)

    def fail(problem, key=None):
        return file_error(path, problem, _line_of(text, key) if key else None)

    unknown = set(data) - _TOP_KEYS
    if unknown:
        raise fail(f"unknown key {sorted(unknown)[0]!r} (allowed: {', '.join(sorted(_TOP_KEYS))})",
                   sorted(unknown)[0])
    for key in ("character", "motions"):
        if key not in data:
            raise fail(f"missing {key!r}")
    if not isinstance(data["character"], str):
        raise fail("character must be a name string", "character")
    motions = data["motions"]
    if not isinstance(motions, list) or not motions or not all(isinstance(m, dict) for m in motions):
        raise fail("motions must be a non-empty array of tables ([[motions]])", "motions")
    for i, m in enumerate(motions):
        kinds = [k for k in ("synth", "file", "bvh", "gltf") if k in m]
        if len(kinds) != 1:
            raise fail(f"motion {i} needs exactly one of synth, file, bvh, gltf (got {kinds or list(m)})", "motions")
        extra = set(m) - {"synth", "file", "bvh", "gltf", "label", "joint_map", "animations", "fps"}
        if extra:
            raise fail(f"motion {i}: unknown key {sorted(extra)[0]!r}", sorted(extra)[0])
        if "synth" in m and (not isinstance(m["synth"], dict)
                             or set(m["synth"]) - {"frames", "seed", "classes"}):
            raise fail(f"motion {i}: synth takes a table of frames, seed, classes", "synth")
    bake = dict(DEFAULT_BAKE)
    given = data.get("bake", {})
    if not isinstance(given, dict):
        raise fail("bake must be a table", "bake")
    unknown = set(given) - set(DEFAULT_BAKE)
    if unknown:
        raise fail(f"bake: unknown key {sorted(unknown)[0]!r} (allowed: {', '.join(DEFAULT_BAKE)})",
                   sorted(unknown)[0])
    bake.update(given)
    if "target_error" in given:
        if "spp" in given:
            raise fail("bake: give spp (fixed) or target_error (adaptive), not both", "target_error")
        if not isinstance(given["target_error"], (int, float)) or isinstance(given["target_error"], bool) \
                or not 0 < given["target_error"] < 0.5:
            raise fail(f"bake.target_error must be a number in (0, 0.5), got {given['target_error']!r}",
                       "target_error")
        bake["spp"] = None
    for key in ("min_spp", "max_spp"):
        if not isinstance(bake[key], int) or isinstance(bake[key], bool) or bake[key] <= 0:
            raise fail(f"bake.{key} must be a positive integer, got {bake[key]!r}", key)
    for key in ("seed", "replicates", "chunk_frames") + (("spp",) if bake["spp"] is not None else ()):
        if not isinstance(bake[key], int) or isinstance(bake[key], bool):
            raise fail(f"bake.{key} must be an integer, got {bake[key]!r}", key)
    if bake["spp"] is not None and bake["spp"] <= 0:
        raise fail(f"bake.spp must be positive, got {bake['spp']}", "spp")
    if not isinstance(bake["max_distance"], (int, float)) or not bake["max_distance"] > 0:
        raise fail(f"bake.max_distance must be a positive number, got {bake['max_distance']!r}", "max_distance")
    cameras = {}
    cams = data.get("cameras", {})
    if not isinstance(cams, dict):
        raise fail("cameras must be a table of tables ([cameras.NAME])", "cameras")
    for name, c in cams.items():
        cameras[name] = _camera(name, c, lambda msg, key=None, n=name: fail(f"camera {n!r}: {msg}", key or f"cameras.{n}"))
    return Scene(str(data.get("name", path.stem)), path, data["character"], tuple(motions), bake,
                 cameras, data.get("out"))


def _camera(name, c, fail) -> CameraSpec:
    if not isinstance(c, dict):
        raise fail("must be a table")
    unknown = set(c) - _CAMERA_KEYS
    if unknown:
        raise fail(f"unknown key {sorted(unknown)[0]!r} (allowed: {', '.join(sorted(_CAMERA_KEYS))})")
    for key in ("target", "direction", "distance"):
        if key not in c:
            raise fail(f"missing {key!r}")
    target = c["target"]
    target = (target,) if isinstance(target, str) else target
    if not isinstance(target, (list, tuple)) or not target or not all(isinstance(t, str) for t in target):
        raise fail("target must be a bone name, a list of bone names, or \"bbox\"")

    def vec(key, default=None):
        v = c.get(key, default)
        if not (isinstance(v, list) and len(v) == 3 and all(isinstance(x, (int, float)) for x in v)):
            raise fail(f"{key} must be 3 numbers, got {v!r}")
        return tuple(float(x) for x in v)

    direction = vec("direction")
    if np.linalg.norm(direction) == 0:
        raise fail("direction must not be zero")
    dist, fov = c["distance"], c.get("fov", 35.0)
    if not isinstance(dist, (int, float)) or dist <= 0:
        raise fail(f"distance must be a positive number, got {dist!r}")
    if not isinstance(fov, (int, float)) or not 0 < fov < 180:
        raise fail(f"fov must be in (0, 180) degrees, got {fov!r}")
    size = []
    for key in ("width", "height"):
        v = c.get(key, 256)
        if not isinstance(v, int) or isinstance(v, bool) or not 0 < v <= 8192:
            raise fail(f"{key} must be an integer in 1..8192, got {v!r}")
        size.append(v)
    return CameraSpec(name, tuple(target), direction, float(dist), vec("offset", [0, 0, 0]),
                      float(fov), size[0], size[1], vec("up", [0, 0, 1]))


def _line_of(text: str, key: str) -> int | None:
    """Best-effort line number of a key or [table] in the TOML text."""
    leaf = key.split(".")[-1]
    for i, line in enumerate(text.splitlines(), 1):
        s = line.strip()
        if s.startswith(f"[{key}]") or s.startswith(f"[[{key}]]") or re.match(rf"{re.escape(leaf)}\s*=", s):
            return i
    return None


_GLTF_SPEC = re.compile(r"\.(glb|gltf)(#[^:]*)?(:|$)", re.IGNORECASE)  # model.glb[#SCENE][:ANIMS]


def load_motion(spec, base_dir: Path | None = None, where: str = "motion"):
    """A Motion from a scene table ({synth|file|bvh: ...}) or a command-line string, checked
    (:meth:`~aomitsuba.motion.Motion.check`: one line naming ``where`` for a motion that
    cannot be posed: no frames, bad fps, non-rotations, absurd translations, ...).

    Strings: ``synth`` (the default 4130-frame library), ``synth:FRAMES`` or
    ``synth:FRAMES:SEED``, ``cmu`` or ``cmu:FPS`` (the shipped CMU library), a path to a
    ``.npz`` motion or a ``.bvh`` clip, or a glTF file's own animations, ``model.glb`` (all) or
    ``model.glb:Walk,Run`` (native motions, :mod:`aomitsuba.motion.gltf`, 30 fps). Tables:
    ``{synth = {frames, seed, classes}}``, ``{cmu = {subjects, clips, fps}}``, ``{file = PATH}``,
    ``{bvh = PATH, joint_map, label, tpose}``, ``{gltf = PATH, animations, fps}``.
    """
    return _load_motion(spec, base_dir, where).check(where)


def _load_motion(spec, base_dir: Path | None, where: str):
    if isinstance(spec, str):
        if spec == "cmu" or spec.startswith("cmu:"):
            try:
                spec = {"cmu": {} if spec == "cmu" else {"fps": float(spec.split(":", 1)[1])}}
            except ValueError:
                raise AomitsubaError(f"{where}: {spec!r} is not cmu[:FPS]") from None
        elif spec == "synth" or spec.startswith("synth:"):
            parts = spec.split(":")[1:]
            try:
                vals = [int(p) for p in parts]
            except ValueError:
                raise AomitsubaError(f"{where}: {spec!r} is not synth[:FRAMES[:SEED]]") from None
            if len(vals) > 2:
                raise AomitsubaError(f"{where}: {spec!r} is not synth[:FRAMES[:SEED]]")
            spec = {"synth": dict(zip(("frames", "seed"), vals))}
        elif _GLTF_SPEC.search(spec):
            m = _GLTF_SPEC.search(spec)
            names = spec[m.end():]
            spec = {"gltf": spec[:m.end() - len(m.group(3))],
                    **({"animations": [a for a in names.split(",") if a]} if names else {})}
        else:
            spec = {"bvh" if spec.lower().endswith(".bvh") else "file": spec}
    base = Path(base_dir) if base_dir is not None else Path.cwd()
    if "synth" in spec:
        s = spec["synth"]
        kw = {"frames": s.get("frames", 4130), "seed": s.get("seed", 0)}
        if "classes" in s:
            kw["classes"] = tuple(s["classes"])
        if not isinstance(kw["frames"], int) or kw["frames"] <= 0:
            raise AomitsubaError(f"{where}: synth frames must be a positive integer, got {kw['frames']!r}")
        return synthesize(**kw)
    if "cmu" in spec:
        c = spec["cmu"] if isinstance(spec["cmu"], dict) else {}
        return cmu_library(c.get("subjects"), c.get("clips"), float(c.get("fps", 30.0)))
    if "file" in spec:
        p = _resolve(spec["file"], base)
        if not p.exists():
            raise file_error(p, "no such motion file (expected a .npz motion, a .bvh clip, or synth[:FRAMES[:SEED]])")
        return Motion.load(p)
    if "gltf" in spec:
        anims = spec.get("animations")
        return gltf_motion(_resolve(spec["gltf"], base), None if anims is None else list(anims),
                           float(spec.get("fps", DEFAULT_FPS)))
    if "bvh" in spec:
        p = _resolve(spec["bvh"], base)
        if not p.exists():
            raise file_error(p, "no such BVH file")
        jm = spec.get("joint_map")
        tp = spec.get("tpose")
        return bvh_to_motion(read_bvh(p), _resolve(jm, base) if jm else None,
                             label=spec.get("label", "mocap"), source=str(p),
                             tpose="auto" if tp is None else str(_resolve(tp, base)))
    raise AomitsubaError(f"{where}: unknown motion {spec!r}")


def _resolve(p, base: Path) -> Path:
    p = Path(p)
    return p if p.is_absolute() else base / p
