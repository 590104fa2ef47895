"""``aomitsuba view``: a static web viewer (WebGL2, three.js) playing motions with the model's AO.

:func:`build_viewer` writes a folder that opens from ``file://`` or any static server:

- ``index.html`` + ``viewer.js`` (``viewer/main.js``, ``viewer/ao.js`` and
  ``viewer/aomitsuba-step.js`` bundled with three.js by esbuild, :mod:`.threejs`: one classic
  script, since browsers refuse ES-module imports of local files) + ``data.js``
  (``window.AOMITSUBA_VIEW``: the meta JSON, the ``.glb`` and the ground truth as base64).
- ``character.glb``: the skinned character with the AO model (:mod:`.gltf`, with the clustered
  models' host layout, :mod:`.host`) and the played rows as glTF animations, one per sequence
  (:mod:`.animation`, named by the sequence's label), so the same file plays in any glTF viewer
  and, with ``aomitsuba-ao.js`` + ``aomitsuba-step.js`` + ``aomitsuba-shaders.js`` (the three.js
  shader chunk, the per-frame step and the formulas' GLSL chunks, :mod:`.chunks`), in a user's
  own three.js scene (``example.html``, served over HTTP, uses the copy of three.js under
  ``three/``).

Nothing per frame is precomputed: the page poses the skeleton with three.js's
``AnimationMixer`` (a clip, or a cross-fade of two) and ``AOModel.update`` computes the shader's
inputs from the bones every frame (the clustered model's pose features and blending, the proxy
model's sphere centres), so any pose plays with its AO. The clustered model's uniforms are
``R m (D+2)`` floats per frame packed in vec4s, the proxy's ``4 S``.

Motions: a bake dataset (zarr; its rows re-posed by ``Dataset.motions()``, and its ground-truth
AO for the GT and error views, shown at the nearest keyframe) or a Motion ``.npz``. ``frames``
selects rows (``A:B:S``; default: the rows of the first sequence).
"""

from __future__ import annotations

import base64
import dataclasses
import json
import os
import shutil
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from ..bake.bake import parse_frames
from ..bake.dataset import Dataset
from ..camera import Camera
from ..errors import AomitsubaError, file_error
from ..motion import Motion, retarget
from ..motion.features import pose_features
from . import animation as an
from . import chunks, gltf, host
from . import host_step as hs
from .threejs import bundle, ensure_threejs

ASSETS = ("index.html", "main.js", "ao.js", "aomitsuba-step.js", "example.html")
THREE_FILES = ("build/three.module.js", "build/three.core.js", "examples/jsm/loaders/GLTFLoader.js",
               "examples/jsm/utils/BufferGeometryUtils.js", "examples/jsm/utils/SkeletonUtils.js",
               "examples/jsm/controls/OrbitControls.js", "LICENSE")
MARKER = ".aomitsuba-viewer"
ENCODINGS = ("f32", "f16", "u8")


@dataclass
class ViewMotion:
    """The frames a viewer plays: rig-local rotations [F,J,3,3], root translation [F,3] (Z up),
    keyframe rate, pose features [F,P] (None for a motion file until computed), ground-truth AO
    [F,V] (datasets only), frame labels [F] and the source rows [F]."""

    local_rotations: np.ndarray
    root_translation: np.ndarray
    fps: float
    features: np.ndarray | None
    gt: np.ndarray | None
    labels: np.ndarray
    rows: np.ndarray
    source: str
    local_translations: np.ndarray | None = None   # [F,J,3] bone head offsets (native motions)
    sequence: np.ndarray | None = None             # [F] the rows' sequence ids (one clip each)
    reference: Motion | None = None                # the host layout's reference motion (the first row's)


def _rows(spec, sequence: np.ndarray, where) -> np.ndarray:
    if spec:
        return parse_frames(spec, len(sequence), str(where))
    return np.flatnonzero(sequence == sequence[0])


def load_view_motion(path, character, frames: str | None = None) -> ViewMotion:
    """The frames of a bake dataset (a folder) or a Motion ``.npz`` posed on ``character``;
    one-line errors naming ``path``."""
    path = Path(path)
    if not path.exists():
        raise file_error(path, "no such motion or dataset")
    if path.is_dir():
        ds = Dataset.open(path)
        ds.require_intact()
        if ds.attrs.get("character_hash") not in (None, "", character.content_hash):
            raise file_error(path, f"baked on character {ds.attrs.get('character')!r} (hash "
                                   f"{ds.attrs.get('character_hash')}), not {character.name!r} here")
        motions = ds.motions()
        if not motions:
            raise file_error(path, "the dataset has no finished frames")
        sequence = np.asarray(ds.sequence)
        rows = _rows(frames, sequence, path)
        starts = np.cumsum([0] + [m.n_frames for m in motions])
        which = np.searchsorted(starts, rows, side="right") - 1
        fps = {motions[i].fps for i in np.unique(which)}
        if len(fps) > 1:
            raise file_error(path, f"the frames {frames!r} mix frame rates {sorted(fps)}; pick rows of one")
        rot, root, tr = [], [], []
        for i in np.unique(which):
            r, t, d = retarget.pose(character, motions[i].subset(rows[which == i] - starts[i]))
            rot.append(r)
            root.append(t)
            tr.append(d)
        gt = np.asarray(ds.ao[rows], np.float32)
        moved = None if all(d is None for d in tr) else np.concatenate(
            [np.zeros((len(r), len(character.skeleton), 3)) if d is None else d for r, d in zip(rot, tr)])
        return ViewMotion(np.concatenate(rot), np.concatenate(root), fps.pop(), np.asarray(ds.features[rows]),
                          gt, np.asarray(ds.labels[rows]).astype(str), rows, str(path), moved, sequence[rows],
                          motions[which[0]])
    try:
        motion = Motion.load(path)
    except AomitsubaError:
        raise
    except Exception as e:  # not a motion file
        raise file_error(path, f"not a motion .npz or bake dataset ({type(e).__name__}: {e})") from None
    rows = _rows(frames, np.asarray(motion.sequence), path)
    m = motion.subset(rows)
    rot, root, moved = retarget.pose(character, m)
    return ViewMotion(rot, root, m.fps, None, None, np.asarray(m.labels).astype(str), rows, str(path), moved,
                      np.asarray(m.sequence), m)


def pose_features_of(model, motion_path, rows) -> np.ndarray:
    m = Motion.load(motion_path).subset(rows)
    P = int(getattr(model, "n_features_in_", 0))
    x = pose_features(m)
    if x.shape[1] != P:                  # a model baked with a ground plane: features carry the root
        x = pose_features(m, with_root=True)
    if x.shape[1] != P:
        raise file_error(motion_path, f"its pose features have {x.shape[1]} dims, the model takes {P}")
    return x


def model_inputs(model, character, vm: ViewMotion) -> np.ndarray:
    """What ``model.predict`` takes for the frames as the page's live step reads them off the
    posed bones (:mod:`.host_step` on the keyframes' bone matrices): skin inputs [F,12J] for
    the proxy model, the pose features [F,P] otherwise (a canonical joint the rig has no bone
    for is held at the training mean there, :mod:`.host`)."""
    anim = an.character_animation(character, vm.local_rotations, vm.root_translation, vm.fps,
                                  local_translations=vm.local_translations)
    lay = host.layout(model, character, vm.reference)
    step = hs.proxy_step if lay["kind"] == "proxy" else hs.pose_features
    key = "skin_inputs" if lay["kind"] == "proxy" else None
    out = [step(lay, b) for b in host.bone_matrices(character, anim)]
    return np.stack([o[key] if key else o for o in out])


def clips(vm: ViewMotion) -> list[tuple[str, np.ndarray]]:
    """The played rows as clips: (name, indices into the rows) per run of one sequence, named
    by its first row's label (a repeated name gets " 2", " 3", ...)."""
    seq = np.zeros(len(vm.rows), int) if vm.sequence is None else np.asarray(vm.sequence)
    cut = np.flatnonzero(np.diff(seq) != 0) + 1
    out, seen = [], {}
    for part in np.split(np.arange(len(seq)), cut):
        base = str(vm.labels[part[0]]) or "motion"
        seen[base] = seen.get(base, 0) + 1
        out.append((base if seen[base] == 1 else f"{base} {seen[base]}", part))
    return out


def default_camera(vertices_zup: np.ndarray, width: int = 480, height: int = 640, fov: float = 30.0):
    """A front-left camera (:class:`aomitsuba.camera.Camera`, Z up) on frame 0's skin [V,3] of
    [F,V,3], far enough that any frame's skin fits when the camera follows the root
    (:func:`camera_at`)."""
    v = np.asarray(vertices_zup, np.float64)
    lo, hi = v.min(1), v.max(1)                                   # [F,3] per frame
    centre, half = (lo[0] + hi[0]) / 2, ((hi - lo) / 2).max(0)
    t = np.tan(np.radians(fov) / 2)
    d = max(half[2] * 1.12 / t, max(half[0], half[1]) * 1.12 * height / width / t) + float(np.linalg.norm(half[:2]))
    eye = centre + d * np.array([0.35, -0.92, 0.17]) / np.linalg.norm([0.35, -0.92, 0.17])
    return Camera("viewer", tuple(map(float, eye)), tuple(map(float, centre)), (0.0, 0.0, 1.0), fov, width, height)


def follow_offsets(root_translation: np.ndarray) -> np.ndarray:
    """[F,3] (Z up) the camera's shift at each frame when it follows the character: the root's
    horizontal travel since frame 0."""
    off = np.asarray(root_translation, np.float64) - np.asarray(root_translation, np.float64)[:1]
    off[:, 2] = 0
    return off


def camera_at(camera, offset):
    """``camera`` moved by ``offset`` [3] (eye and target)."""
    o = np.asarray(offset, np.float64)
    return dataclasses.replace(camera, eye=tuple(map(float, np.asarray(camera.eye) + o)),
                               target=tuple(map(float, np.asarray(camera.target) + o)))


def camera_json(camera, near: float = 0.05, far: float = 100.0) -> dict:
    """The camera in the glTF (Y up) frame, as ``main.js`` reads it."""
    y = lambda p: [float(v) for v in an.Z_UP_TO_Y_UP @ np.asarray(p, np.float64)]  # noqa: E731
    return {"eye": y(camera.eye), "target": y(camera.target), "up": y(camera.up), "fov": camera.fov_deg,
            "width": camera.width, "height": camera.height, "near": near, "far": far}


def _asset(name: str) -> bytes:
    return resources.files(__package__).joinpath("viewer", name).read_bytes()


def _prepare_out(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise file_error(out, "exists and is not a folder")
    if out.is_dir() and any(out.iterdir()) and not (out / MARKER).exists():
        raise file_error(out, "is a non-empty folder that aomitsuba view did not write; choose another --out")


def build_viewer(model, character, motion_path, out, encoding: str = "f16", frames: str | None = None,
                 title: str | None = None) -> dict:
    """Write the viewer folder ``out`` (module docstring). Checks everything before writing;
    the folder appears whole (built beside it, then renamed). Returns {"files": {name: bytes},
    "frames": F, "kind": ..., "camera": Camera}."""
    out = Path(out)
    if encoding not in ENCODINGS:
        raise AomitsubaError(f"unknown encoding {encoding!r} (choose from {', '.join(ENCODINGS)})")
    _prepare_out(out)
    V = character.n_vertices
    if np.shape(model.coef_)[-2] != V:
        raise AomitsubaError(f"the model has {np.shape(model.coef_)[-2]} vertices, character {character.name!r} has {V}")
    vm = load_view_motion(motion_path, character, frames)
    pose = model.input_kind == "pose"     # pose features (else skinning matrices, from the motion)
    if vm.features is None and pose:
        vm.features = pose_features_of(model, motion_path, vm.rows)
    if vm.features is not None and pose and vm.features.shape[1] != model.n_features_in_:
        raise file_error(motion_path, f"its features have {vm.features.shape[1]} dims, the model takes "
                                      f"{model.n_features_in_}")
    if vm.gt is not None and vm.gt.shape[1] != V:
        raise file_error(motion_path, f"its AO has {vm.gt.shape[1]} vertices, the character {V}")
    kind = model.family
    host.layout(model, character, vm.reference)              # the live step must exist: say why not here
    anim = an.character_animation(character, vm.local_rotations, vm.root_translation, vm.fps,
                                  local_translations=vm.local_translations)
    parts = clips(vm)
    anims = []
    for name, idx in parts:
        a = an.character_animation(character, vm.local_rotations[idx], vm.root_translation[idx], vm.fps,
                                   local_translations=None if vm.local_translations is None
                                   else vm.local_translations[idx], info={"source": vm.source,
                                   "rows": [int(vm.rows[idx[0]]), int(vm.rows[idx[-1]])]})
        a.name = name
        anims.append(a)
    glb = gltf.glb_bytes(model, character, encoding, "column", animation=anims, host_motion=vm.reference)
    verts = an.skin_keyframes(character, anim) @ an.Z_UP_TO_Y_UP                       # back to Z up
    cam = default_camera(verts)
    root = int(np.flatnonzero(np.asarray(character.skeleton.parents) < 0)[0])
    meta = {"title": title or f"{character.name} · {Path(str(vm.source)).name}", "frames": int(anim.n_frames),
            "fps": anim.fps, "encoding": encoding, "kind": kind, "camera": camera_json(cam),
            "clips": [{"name": n, "start": int(i[0]), "frames": int(len(i))} for n, i in parts],
            "root_bone": root, "follow0": [float(v) for v in an.joint_matrices(character, anim)[0, root, :3, 3]],
            "labels": [str(s) for s in vm.labels], "rows": [int(r) for r in vm.rows], "has_gt": vm.gt is not None}
    payload = {"meta": meta, "glb": base64.b64encode(glb).decode(),
               "gt": base64.b64encode(vm.gt.astype("<f2").tobytes()).decode() if vm.gt is not None else None}
    folder = ensure_threejs()
    tmp = out.with_name(f".{out.name}.tmp-{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    try:
        (tmp / "src").mkdir(parents=True)
        for name in ASSETS:
            (tmp / "src" / name).write_bytes(_asset(name))
        (tmp / "src" / chunks.JS_MODULE).write_text(chunks.js_module())     # ao.js imports the shader chunks
        bundle(tmp / "src" / "main.js", tmp / "viewer.js")
        (tmp / "index.html").write_bytes(_asset("index.html"))
        (tmp / "example.html").write_bytes(_asset("example.html"))
        for name, data in chunks.runtime_files().items():     # aomitsuba-ao.js, -step.js, -shaders.js
            (tmp / name).write_bytes(data)
        shutil.rmtree(tmp / "src")
        (tmp / "data.js").write_text("window.AOMITSUBA_VIEW = " + json.dumps(payload) + ";\n", encoding="utf-8")
        (tmp / "character.glb").write_bytes(glb)
        for rel in THREE_FILES:
            dst = tmp / "three" / rel
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(folder / "node_modules" / "three" / rel, dst)
        (tmp / MARKER).write_text(json.dumps({"three": folder.name}) + "\n")
        files = {str(p.relative_to(tmp)): p.stat().st_size for p in sorted(tmp.rglob("*")) if p.is_file()}
        if out.exists():
            shutil.rmtree(out)
        tmp.rename(out)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return {"files": files, "frames": int(anim.n_frames), "kind": kind, "camera": cam, "animation": anim,
            "clips": anims, "view_motion": vm}
