"""A small skinned glTF 2.0 character built with pygltflib, for the glTF loader's tests.

Nodes: ``Armature`` (scale 2, not a joint) > joints ``Base`` > ``Middle`` (+1 Y) > ``Tip`` (+1 Y),
and a rigid mesh node ``Cap`` under ``Tip`` (+0.5 Y, a unit cube of half size 0.1). The skinned
mesh ``Skin`` (a square tube, half width 0.2, around Y from 0 to 2, in armature space) has two
primitives that meet at y = 1 with duplicated, coincident vertices: primitive 0 rings y = 0, 1;
primitive 1 rings y = 1, 2. Weights do not sum to 1: ring y=0 Base 1.5; ring y=1 Base 0.5 +
Middle 0.5; ring y=2 Middle 2. Both have one morph target; primitive 1 a material with a texture.
Animation ``Bend``: Middle turns 0 -> 90 deg about +Z (LINEAR, t = 0..1 s) and Tip moves from
(0,1,0) to (0,1.5,0) in Middle's frame.
"""

from __future__ import annotations

import base64

import numpy as np

HALF = 0.2
SCALE = 2.0
RING = np.array([[-HALF, -HALF], [HALF, -HALF], [HALF, HALF], [-HALF, HALF]])  # (x, z)
# 1x1 PNG (white)
PNG = base64.b64decode("iVBORw0KGgoAAAANSUhEUgAAAAEAAAABCAYAAAAfFcSJAAAADUlEQVR42mP8/5+hHgAHggJ/PchI7wAAAABJRU5ErkJggg==")


def ring(y, width=1.0):
    return np.c_[width * RING[:, 0], np.full(4, y), width * RING[:, 1]]


def tube_faces(a, b):
    """Outward triangles of the side between ring a (indices a..a+3) and ring b above it."""
    out = []
    for k in range(4):
        k2 = (k + 1) % 4
        out += [[a + k, a + k2, b + k2], [a + k, b + k2, b + k]]
    return out


def build(path, skinned: bool = True, scenes: int = 1, animate: bool = True, width: float = 1.0) -> None:
    """Write the character to ``path`` (``width`` scales the tube's cross-section)."""
    import pygltflib as g
    gl = g.GLTF2(asset=g.Asset(version="2.0"))
    blob = bytearray()

    def view(a, target=None):
        nonlocal blob
        blob += b"\0" * (-len(blob) % 4)
        raw = np.ascontiguousarray(a).tobytes()
        gl.bufferViews.append(g.BufferView(buffer=0, byteOffset=len(blob), byteLength=len(raw), target=target))
        blob += raw
        return len(gl.bufferViews) - 1

    def acc(a, ctype, atype, target=None, minmax=False):
        a = np.ascontiguousarray(a)
        x = g.Accessor(bufferView=view(a, target), componentType=ctype, count=len(a), type=atype)
        if minmax:
            x.min, x.max = a.min(0).tolist(), a.max(0).tolist()
        gl.accessors.append(x)
        return len(gl.accessors) - 1

    F, U8, U16 = 5126, 5121, 5123
    prims = []
    for lo, hi, wlo, whi in ((0, 1, ([0], [1.5]), ([0, 1], [0.5, 0.5])),
                             (1, 2, ([0, 1], [0.5, 0.5]), ([1], [2.0]))):
        pos = np.r_[ring(lo, width), ring(hi, width)].astype(np.float32)
        faces = tube_faces(0, 4) + ([[0, 2, 1], [0, 3, 2]] if lo == 0 else [[4, 5, 6], [4, 6, 7]])
        joints = np.zeros((8, 4), np.uint8)
        weights = np.zeros((8, 4), np.float32)
        for rows, (js, ws) in ((slice(0, 4), wlo), (slice(4, 8), whi)):
            joints[rows, :len(js)] = js
            weights[rows, :len(ws)] = ws
        attrs = {"POSITION": acc(pos, F, "VEC3", 34962, True)}
        if skinned:
            attrs["JOINTS_0"] = acc(joints, U8, "VEC4", 34962)
            attrs["WEIGHTS_0"] = acc(weights, F, "VEC4", 34962)
        p = g.Primitive(attributes=g.Attributes(**attrs),
                        indices=acc(np.array(faces, np.uint16).ravel(), U16, "SCALAR", 34963), mode=4)
        delta = np.zeros((8, 3), np.float32)
        delta[4:, 1] = 0.1 * lo                  # primitive 1's top ring moves up
        p.targets = [{"POSITION": acc(delta, F, "VEC3", 34962, True)}]
        if lo == 1:
            p.attributes.TEXCOORD_0 = acc(np.c_[np.arange(8) % 4 / 4, np.arange(8) // 4].astype(np.float32),
                                          F, "VEC2", 34962)
            p.material = 0
        prims.append(p)
    gl.meshes.append(g.Mesh(name="Skin", primitives=prims, weights=[0.0]))
    cube = np.array([[x, y, z] for x in (-.1, .1) for y in (-.1, .1) for z in (-.1, .1)], np.float32)
    cfaces = [[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
              [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]]
    gl.meshes.append(g.Mesh(name="Cap", primitives=[g.Primitive(
        attributes=g.Attributes(POSITION=acc(cube, F, "VEC3", 34962, True)),
        indices=acc(np.array(cfaces, np.uint16).ravel(), U16, "SCALAR", 34963), mode=4)]))
    gl.images.append(g.Image(bufferView=view(np.frombuffer(PNG, np.uint8)), mimeType="image/png"))
    gl.samplers.append(g.Sampler())
    gl.textures.append(g.Texture(source=0, sampler=0))
    gl.materials.append(g.Material(name="paint", pbrMetallicRoughness=g.PbrMetallicRoughness(
        baseColorTexture=g.TextureInfo(index=0))))
    # nodes: 0 Armature, 1 Base, 2 Middle, 3 Tip, 4 Cap, 5 Skin
    gl.nodes = [g.Node(name="Armature", scale=[SCALE] * 3, children=[1]),
                g.Node(name="Base", children=[2]),
                g.Node(name="Middle", translation=[0, 1, 0], children=[3]),
                g.Node(name="Tip", translation=[0, 1, 0], children=[4]),
                g.Node(name="Cap", translation=[0, 0.5, 0], mesh=1),
                g.Node(name="SkinNode", mesh=0, skin=0 if skinned else None)]
    ibm = np.stack([np.linalg.inv(m) for m in _rest_local()]).transpose(0, 2, 1).astype(np.float32)
    gl.skins.append(g.Skin(joints=[1, 2, 3], skeleton=1, inverseBindMatrices=acc(ibm.reshape(3, 16), F, "MAT4")))
    gl.scenes = [g.Scene(name="main", nodes=[0, 5])]
    if scenes > 1:
        gl.scenes.append(g.Scene(name="other", nodes=[0, 5]))
    gl.scene = 0
    if animate:
        t = np.array([0.0, 1.0], np.float32)[:, None]
        s2 = np.sqrt(0.5)
        rot = np.array([[0, 0, 0, 1], [0, 0, s2, s2]], np.float32)
        tr = np.array([[0, 1, 0], [0, 1.5, 0]], np.float32)
        ti = acc(t, F, "SCALAR")
        gl.accessors[ti].min, gl.accessors[ti].max = [0.0], [1.0]
        gl.animations.append(g.Animation(name="Bend", samplers=[
            g.AnimationSampler(input=ti, output=acc(rot, F, "VEC4"), interpolation="LINEAR"),
            g.AnimationSampler(input=ti, output=acc(tr, F, "VEC3"), interpolation="LINEAR")],
            channels=[g.AnimationChannel(sampler=0, target=g.AnimationChannelTarget(node=2, path="rotation")),
                      g.AnimationChannel(sampler=1, target=g.AnimationChannelTarget(node=3, path="translation"))]))
    gl.buffers.append(g.Buffer(byteLength=len(blob)))
    gl.set_binary_blob(bytes(blob))
    gl.save_binary(str(path))


def _rest_local():
    """Joint matrices relative to the armature at rest: Base, Middle, Tip."""
    out = []
    for y in (0.0, 1.0, 2.0):
        m = np.eye(4)
        m[1, 3] = y
        out.append(m)
    return out


def to_z_up(p):
    """glTF Y-up points [...,3] -> the project's Z up."""
    p = np.asarray(p, float)
    return np.stack([p[..., 0], -p[..., 2], p[..., 1]], -1)


def bent(p, u: float):
    """Where an armature-space point of the tube follows Middle (turned ``u`` of 90 deg about Z
    at (0,1,0)), before the armature scale."""
    a = np.deg2rad(90 * u)
    c, s = np.cos(a), np.sin(a)
    q = np.asarray(p, float) - (0, 1, 0)
    return np.stack([c * q[..., 0] - s * q[..., 1], s * q[..., 0] + c * q[..., 1] + 1, q[..., 2]], -1)


def add_tpose_animation(src, character, out, name: str = "TPose") -> None:
    """Copy the skinned glb ``src`` written by :func:`aomitsuba.export.gltf.save_glb` for
    ``character`` (its nodes 0..J-1 are the bones) with a one-key animation ``name`` that holds
    the character's T-pose (each bone's rest local rotation times its ``tpose`` rotation)."""
    import pygltflib as g

    from aomitsuba.export.gltf import Z_UP_TO_Y_UP
    from aomitsuba.motion.rotation import matrix_quaternion
    gl = g.GLTF2().load(str(src))
    c4 = np.eye(4)
    c4[:3, :3] = Z_UP_TO_Y_UP
    rest = c4 @ character.skeleton.rest_matrices
    blob = bytearray(gl.binary_blob())
    acc = _float_accessors(gl, blob)

    t = acc(np.zeros((1, 1)), "SCALAR")
    samplers, chans = [], []
    for j, p in enumerate(character.skeleton.parents):
        local = rest[j] if p < 0 else np.linalg.solve(rest[p], rest[j])
        q = matrix_quaternion(local[:3, :3] @ character.tpose[j])
        samplers.append(g.AnimationSampler(input=t, output=acc(np.array([q]), "VEC4")))
        chans.append(g.AnimationChannel(sampler=j, target=g.AnimationChannelTarget(node=j, path="rotation")))
    gl.animations.append(g.Animation(name=name, samplers=samplers, channels=chans))
    gl.buffers[0].byteLength = len(blob)
    gl.set_binary_blob(bytes(blob))
    gl.save_binary(str(out))


def add_turn_animations(src, out, turns) -> None:
    """Copy the glb ``src`` with one animation per ``turns`` entry ``(name, node name, axis [3],
    degrees)``: that node turns from its rest rotation by 0 -> degrees -> 0 about ``axis`` (its
    local frame) over 1 s (keys at 0, 0.5, 1 s, LINEAR)."""
    import pygltflib as g

    from aomitsuba.motion.rotation import matrix_quaternion
    gl = g.GLTF2().load(str(src))
    blob = bytearray(gl.binary_blob())
    acc = _float_accessors(gl, blob)

    names = [n.name for n in gl.nodes]
    for name, node, axis, degrees in turns:
        j = names.index(node)
        rest = gl.nodes[j].rotation or [0.0, 0.0, 0.0, 1.0]
        x, y, z, w = rest
        r0 = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                       [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                       [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
        keys = []
        for a in (0.0, np.radians(degrees), 0.0):
            u = np.asarray(axis, float) / np.linalg.norm(axis)
            k = np.array([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
            turn = np.eye(3) + np.sin(a) * k + (1 - np.cos(a)) * k @ k
            keys.append(matrix_quaternion(r0 @ turn))
        t = acc(np.array([[0.0], [0.5], [1.0]]), "SCALAR")
        sampler = g.AnimationSampler(input=t, output=acc(np.array(keys), "VEC4"))
        gl.animations.append(g.Animation(name=name, samplers=[sampler], channels=[
            g.AnimationChannel(sampler=0, target=g.AnimationChannelTarget(node=j, path="rotation"))]))
    gl.buffers[0].byteLength = len(blob)
    gl.set_binary_blob(bytes(blob))
    gl.save_binary(str(out))


def _float_accessors(gl, blob: bytearray):
    """``acc(array, type) -> accessor index``: appends float32 data to ``blob`` (the document's
    binary buffer, 4-byte aligned) as a bufferView and accessor of ``gl`` (SCALAR ones with the
    min/max glTF requires of animation inputs)."""
    import pygltflib as g

    def acc(a, atype):
        a = np.ascontiguousarray(a, np.float32)
        blob.extend(b"\0" * (-len(blob) % 4))
        gl.bufferViews.append(g.BufferView(buffer=0, byteOffset=len(blob), byteLength=a.nbytes))
        blob.extend(a.tobytes())
        extra = {"min": [float(a.min())], "max": [float(a.max())]} if atype == "SCALAR" else {}
        gl.accessors.append(g.Accessor(bufferView=len(gl.bufferViews) - 1, componentType=5126,
                                       count=len(a), type=atype, **extra))
        return len(gl.accessors) - 1
    return acc
