"""Characters: a rest-pose skin, its skeleton and skin weights.

``load_character("makehuman")`` reads the cached CC0 MakeHuman hm08 body
(see :mod:`.makehuman`), ``load_character("procedural")`` builds the embedded default
(see :mod:`.procedural`), ``load_character("model.glb")`` reads a user's skinned glTF 2.0
(see :mod:`.gltf`).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..errors import AomitsubaError
from .gltf_file import is_gltf
from .humanoid import recognise
from .skeleton import Skeleton

CHARACTERS = ("makehuman", "procedural")


@dataclass(frozen=True, eq=False)
class Character:
    """A skinned character at rest (bind pose), metres, Z up, facing -Y, its left side at +X.

    Attributes:
        name: "makehuman", "procedural", or a user's name.
        vertices: [V,3] float64 rest positions.
        faces: [T,3] int32 triangles (counter-clockwise seen from outside).
        skeleton: the bone hierarchy at rest.
        weights: [V,J] float32 skin weights, rows sum to 1, columns in skeleton order.
        tpose: [J,3,3] float64 local rotations (see :mod:`aomitsuba.character.skinning`)
            that take the bind pose to the T-pose (identity where the bind pose is one).
        source_indices: [V] int64, each vertex's index in the source asset (OBJ order),
            so per-vertex data maps back onto the original file.
        joint_map: a user's {bone name: canonical joint name} (a character TOML's
            ``[joint_map]``), overriding rig recognition (None: recognised, see :attr:`humanoid`).
    """

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    skeleton: Skeleton
    weights: np.ndarray
    tpose: np.ndarray
    source_indices: np.ndarray
    joint_map: dict | None = None

    @property
    def n_vertices(self) -> int:
        return len(self.vertices)

    @cached_property
    def humanoid(self):
        """The :class:`~aomitsuba.character.humanoid.Humanoid` mapping of the rig: bone ->
        canonical joint, recognised from names or topology, or ``joint_map`` when given."""
        return recognise(self.skeleton, self.weights, self.joint_map)

    @cached_property
    def content_hash(self) -> str:
        """Identity of the skin: 16 hex digits over vertices, faces, weights and bone names."""
        h = hashlib.sha256()
        h.update(np.ascontiguousarray(self.vertices, np.float32).tobytes())
        h.update(np.ascontiguousarray(self.faces, np.int32).tobytes())
        h.update(np.ascontiguousarray(self.weights, np.float32).round(5).tobytes())
        h.update("\0".join(self.skeleton.names).encode())
        return h.hexdigest()[:16]


def load_character(name: str) -> Character:
    """Load a character by name ("makehuman" needs `aomitsuba assets fetch` first), from a
    character TOML file (see :func:`aomitsuba.character.makehuman.load_character_file`) or from a
    skinned glTF 2.0 file, ``model.glb`` or ``model.glb#SCENE`` (see :mod:`.gltf`)."""
    # the loaders import Character from this module (an import cycle at the top)
    if name == "makehuman":
        from .makehuman import load_makehuman
        return load_makehuman()
    if name == "procedural":
        from .procedural import build_procedural
        return build_procedural()
    if name.endswith(".toml"):
        from .makehuman import load_character_file
        return load_character_file(name)
    from .gltf import load_gltf
    if is_gltf(name):
        return load_gltf(name)
    raise AomitsubaError(f"unknown character {name!r} (choose from {', '.join(CHARACTERS)}, "
                         "a character .toml file, or a skinned glTF .glb/.gltf[#SCENE])")


def load_recorded_character(name: str, content_hash: str | None, where, what: str = "baked") -> Character:
    """:func:`load_character` of a character a dataset or model recorded (by name and content
    hash): AomitsubaError naming ``where`` when the character here is another one (a changed
    file or asset version). ``content_hash`` None or empty: not checked (older files)."""
    ch = load_character(name)
    if content_hash and content_hash != ch.content_hash:
        raise AomitsubaError(f"{where}: character {name!r} here (hash {ch.content_hash}) is not the one "
                             f"{what} (hash {content_hash})")
    return ch
