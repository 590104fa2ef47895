"""The motion as a glTF animation of the exported skin (aomitsuba.export.animation)."""

import numpy as np
import pytest
from _export_data import fitted

from aomitsuba.export import animation as an
from aomitsuba.export import gltf, validator


@pytest.fixture(scope="module")
def character():
    from aomitsuba.character import load_character
    return load_character("procedural")


@pytest.fixture(scope="module")
def motion():
    from aomitsuba.motion.synth import synthesize
    return synthesize(frames=12, seed=3)


@pytest.fixture(scope="module")
def anim(character, motion):
    from aomitsuba.motion import retarget
    rot = retarget.local_rotations(character, motion)
    return an.character_animation(character, rot, retarget.root_translation(character, motion), motion.fps,
                                  {"ao_weight": np.arange(12 * 3, dtype=np.float32).reshape(12, 3)})


def test_quaternions_round_trip():
    from scipy.spatial.transform import Rotation
    r = Rotation.random(500, random_state=1)
    m = r.as_matrix()
    q = an.quaternions(m)
    assert np.allclose(an.rotation_matrices(q), m, atol=1e-12)
    assert np.allclose(np.abs((q * r.as_quat()).sum(1)), 1, atol=1e-12)   # scipy is (x, y, z, w) too


def test_keyframes_pose_the_skin_as_the_motion_stage(character, motion, anim):
    """At its keyframes the animation, read the way a glTF viewer reads it (rest nodes +
    animated rotations + root translation, 4 influences), gives the posed skin of
    ``motion.retarget`` (same 4 influences), turned to Y up."""
    from aomitsuba.character.kinematics import forward_kinematics, skinning_matrices
    from aomitsuba.character.skinning import lbs_numpy, top_influences
    from aomitsuba.motion import retarget
    got = an.skin_keyframes(character, anim)
    rot = retarget.local_rotations(character, motion)
    a = skinning_matrices(character.skeleton, forward_kinematics(character.skeleton, rot,
                                                                 retarget.root_translation(character, motion)))
    j, w = top_influences(character.weights, 4)
    dense = np.zeros_like(character.weights, dtype=np.float64)
    np.put_along_axis(dense, j, w / w.sum(1, keepdims=True), 1)
    want = lbs_numpy(character.vertices, dense, a) @ an.Z_UP_TO_Y_UP.T
    assert np.abs(got - want).max() < 1e-5
    assert np.abs(got[0] - got[-1]).max() > 0.05     # the motion moves the skin


def test_animated_glb_validates_and_keeps_the_static_export(tmp_path, character, anim, gltf_validator):
    import pygltflib
    model = fitted(n_clusters=3, n_dims=2, n_vertices=character.n_vertices)[0]
    plain = gltf.glb_bytes(model, character, "u8", "column")
    assert plain == gltf.glb_bytes(model, character, "u8", "column", animation=None)
    path = tmp_path / "anim.glb"
    gltf.save_glb(model, character, path, "u8", animation=anim)
    report = gltf_validator(path)
    assert report["issues"]["numErrors"] == 0, validator.summary(report)
    assert report["issues"]["numWarnings"] == 0, validator.summary(report)
    g = pygltflib.GLTF2().load_binary(str(path))
    (a,) = g.animations
    J = len(character.skeleton)
    assert len(a.channels) == J + 1 and {c.target.path for c in a.channels} == {"rotation", "translation"}
    info = a.extras["aomitsuba"]
    d = info["frames"]["ao_weight"]
    bv = g.bufferViews[d["bufferView"]]
    raw = g.binary_blob()[bv.byteOffset:bv.byteOffset + bv.byteLength]
    assert np.array_equal(np.frombuffer(raw, d["dtype"]).reshape(d["shape"]), anim.frame_data["ao_weight"])
    assert info["fps"] == anim.fps
    (tmp_path / "plain.glb").write_bytes(plain)
    assert np.array_equal(gltf.read_glb(path).coef_, gltf.read_glb(tmp_path / "plain.glb").coef_)


def test_a_glb_characters_own_animation_keeps_its_joint_translations(tmp_path):
    """A native motion whose joints translate (a glTF character's clip: the test tube's Tip
    slides off Middle) is written with those bones' translation channels, and the glb skins
    exactly as the pipeline poses it."""
    import warnings

    from _gltf_builder import build

    from aomitsuba.character.gltf import read_gltf
    from aomitsuba.motion import retarget
    from aomitsuba.motion.gltf import gltf_motion
    path = tmp_path / "tube.glb"
    build(path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")   # the weights-normalized note
        ch, _ = read_gltf(str(path))
    m = gltf_motion(str(path), fps=4)
    rot, root, moved = retarget.pose(ch, m)
    assert moved is not None and np.abs(moved).max() > 0.1
    anim = an.character_animation(ch, rot, root, m.fps, local_translations=moved)
    tip = ch.skeleton.names.index("Tip")
    assert tip in anim.translations and len(anim.translations) == 2     # the root and Tip
    want, _ = retarget.skin(ch, m, backend="numpy")
    got = an.skin_keyframes(ch, anim) @ an.Z_UP_TO_Y_UP                           # glTF Y up -> Z up
    np.testing.assert_allclose(got, want, atol=1e-5)
    # without the translations the tip would not slide: the check above can fail
    still = an.skin_keyframes(ch, an.character_animation(ch, rot, root, m.fps)) @ an.Z_UP_TO_Y_UP
    assert np.abs(still - want).max() > 0.05
