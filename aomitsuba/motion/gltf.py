"""A glTF character's own animations as native motions (:attr:`aomitsuba.motion.Motion.native`).

``gltf_motion("model.glb", animations=None, fps=30)``: every animation of the file (or the named
ones), each sampled at ``fps`` from t = 0 to its last key (``floor(duration * fps) + 1`` frames),
one sequence per animation, every frame labelled with the animation's name
(:mod:`aomitsuba.character.gltf_anim` samples them). The pose of each frame is the whole node
graph evaluated, so a non-joint ancestor that moves counts too. Per joint j of
the character :func:`aomitsuba.character.gltf.read_gltf` builds (same order, names, rest frames):

- ``W_j`` the rotation of the joint's world frame (scale divided out), ``h_j`` its origin, in
  Z up; ``G_j = W_j Rest_j^T`` the turn from the rest pose; ``rotations[:, j] = G_p^T G_j``
  (root: ``G_j``), so ``G_j = G_p @ rotations[:, j]`` down ``parents``.
- ``translations[:, j] = G_p^T (h_j - h_p) - (rest_j - rest_p)`` (the head's offset off its rest
  place, see :mod:`aomitsuba.motion`); roots: ``root_translation`` = the first root's
  ``h - rest``, other roots their offset beyond it.

Morph target weights (``weights`` channels) are not applied, and joint scale channels are
dropped (bones stay rigid); the importer says so when a file has them.
"""

from __future__ import annotations

import warnings

import numpy as np

from ..character.gltf import read_gltf
from ..character.gltf_anim import animated_world, channels, rigid_rotations
from ..character.gltf_file import Y_UP_TO_Z_UP4, GltfFile, split_spec
from ..errors import Note, file_error
from . import Motion

DEFAULT_FPS = 30.0


def animation_names(path) -> list[str]:
    f = GltfFile(split_spec(path)[0])
    return [a.name or f"animation{i}" for i, a in enumerate(f.doc.animations or [])]


def gltf_motion(spec, animations=None, fps: float = DEFAULT_FPS) -> Motion:
    """The file's animations (all, or those named in ``animations``) as one native Motion."""
    path, scene = split_spec(spec)
    with warnings.catch_warnings():  # notes about the skin are the character loader's to give
        warnings.simplefilter("ignore", Note)
        character, layout = read_gltf(spec)
    f = GltfFile(path)
    anims = list(f.doc.animations or [])
    names = [a.name or f"animation{i}" for i, a in enumerate(anims)]
    if not anims:
        raise file_error(path, "has no animations")
    wanted = names if animations is None else list(animations)
    unknown = [a for a in wanted if a not in names]
    if unknown:
        raise file_error(path, f"no animation {unknown[0]!r} (it has {', '.join(names)})")
    if not fps > 0:
        raise file_error(path, f"fps must be positive, got {fps}")
    roots = f.scene_roots(scene)
    skel = character.skeleton
    order = layout.joints
    par = np.asarray(skel.parents)
    rest_h = skel.heads
    parts, dropped = [], set()
    for seq, name in enumerate(wanted):
        anim = anims[names.index(name)]
        duration = max(float(ch[2].max()) for ch in channels(f, anim))
        n = int(np.floor(duration * fps + 1e-6)) + 1
        world, lost = animated_world(f, roots, anim, np.arange(n) / fps, set(order))
        dropped |= lost
        mats = np.stack([world[j] for j in order], 1)                   # [F,J,4,4] Y up
        mats = Y_UP_TO_Z_UP4 @ mats
        heads = mats[..., :3, 3]
        w = rigid_rotations(mats[..., :3, :3].reshape(-1, 3, 3)).reshape(n, len(order), 3, 3)
        g = w @ np.swapaxes(skel.rest_rotations, -1, -2)[None]
        rot = np.empty_like(g)
        moved = np.zeros((n, len(order), 3))
        roots_j = np.flatnonzero(par < 0)
        root_t = heads[:, roots_j[0]] - rest_h[roots_j[0]]
        for j, p in enumerate(par):
            if p < 0:
                rot[:, j] = g[:, j]
                moved[:, j] = heads[:, j] - rest_h[j] - root_t
            else:
                rot[:, j] = np.swapaxes(g[:, p], -1, -2) @ g[:, j]
                moved[:, j] = (np.einsum("fki,fk->fi", g[:, p], heads[:, j] - heads[:, p])
                               - (rest_h[j] - rest_h[p]))
        parts.append((rot, root_t, moved, np.full(n, name), np.full(n, seq), np.arange(n)))
    if dropped:
        warnings.warn(f"{path}: not applied: {', '.join(sorted(dropped))}", Note, stacklevel=2)
    cat = [np.concatenate([p[k] for p in parts]) for k in range(6)]
    height = float(np.ptp(rest_h[:, 2])) / 2 or 1.0   # scales the ground feature only
    return Motion(skel.names, cat[0], cat[1], float(fps), cat[3], cat[4], cat[5], str(spec),
                  height, None, tuple(int(p) for p in par), cat[2])

