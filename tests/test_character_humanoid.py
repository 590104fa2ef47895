"""Rig recognition (aomitsuba.character.humanoid): the procedural character written as a glb
under every built-in naming (scripts/rig_variants.py) loads as the same humanoid, and the shipped
CMU library poses it as it poses the original."""

import dataclasses
import json
import warnings

import numpy as np
import pytest
from _scripts import load_script

from aomitsuba.character import load_character
from aomitsuba.character.humanoid import recognise
from aomitsuba.character.procedural import build_procedural
from aomitsuba.character.regions import body_regions
from aomitsuba.character.rig_names import REQUIRED, parse_name
from aomitsuba.errors import AomitsubaError
from aomitsuba.model.spheres import ProxyRig, features, skin_inputs
from aomitsuba.motion.cmu import cmu_library
from aomitsuba.motion.retarget import skin

NAMING_OF = {"mixamo": "mixamo", "mixamo-unprefixed": "mixamo", "unreal": "unreal", "vrm": "vrm",
             "character-creator": "character-creator", "blender": "blender"}


@pytest.fixture(scope="module")
def rv():
    return load_script("rig_variants")


@pytest.fixture(scope="module")
def native():
    return build_procedural()


@pytest.fixture(scope="module")
def motion():
    return cmu_library((3,), fps=3).subset(slice(0, 12))


def _load(tmp_path, data, name="c.glb"):
    path = tmp_path / name
    path.write_bytes(data)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_character(str(path))


@pytest.mark.parametrize("name, want", [
    ("mixamorig:LeftHandThumb1", ("L", "handthumb", 1)), ("mixamorig1:Spine2", (None, "spine", 2)),
    ("thigh_l", ("L", "thigh", None)), ("J_Bip_L_UpperLeg", ("L", "upperleg", None)),
    ("DEF-upper_arm.L", ("L", "upperarm", None)), ("UpperArm.R", ("R", "upperarm", None)),
    ("LHipJoint", ("L", "hipjoint", None)), ("CC_Base_R_Thigh", ("R", "thigh", None)),
    ("RightToe_End", ("R", "toeend", None))])
def test_parse_name(name, want):
    assert parse_name(name) == want


@pytest.mark.parametrize("naming", sorted(NAMING_OF))
def test_every_naming_loads_as_the_same_humanoid(rv, native, motion, tmp_path, naming):
    ch = _load(tmp_path, rv.variant_glb(native, naming))
    h = ch.humanoid
    assert h.naming == NAMING_OF[naming] and h.rest == "T-pose" and not h.missing and not h.problems
    rename = rv.RENAMES[naming]
    for joint in set(REQUIRED) | {"Head", "Neck", "LeftFoot", "RightHand", "Spine1", "LowerBack"}:
        assert h.joint_map[rename[joint]] == joint, joint
    for extra, _, _ in rv.EXTRA[naming]:
        if extra in ch.skeleton.names:
            assert extra not in h.joint_map and extra in h.ignored
    # the same skin, the same regions and proxy groups, the same pose under the CMU library
    np.testing.assert_array_equal(body_regions(ch), body_regions(native))
    m = rv.hold_still(motion, rv.DIFFERS[naming])
    two = m.subset(slice(0, 2))
    f_native = features(ProxyRig.of(native), skin_inputs(native, two), backend="numpy")
    f_variant = features(ProxyRig.of(ch), skin_inputs(ch, two), backend="numpy")
    np.testing.assert_allclose(f_variant, f_native, atol=2e-5)
    posed_native = skin(native, m, backend="numpy")[0]
    posed = skin(ch, m, backend="numpy")[0]
    assert np.abs(posed - posed_native).max() <= 1e-5


def test_a_pose_is_brought_to_the_t_pose(rv, native, motion, tmp_path):
    ch = _load(tmp_path, rv.variant_glb(native, "mixamo", a_pose=True))
    assert ch.humanoid.rest == "A-pose" and ch.humanoid.arm_angle == pytest.approx(45.0, abs=0.5)
    m = rv.hold_still(motion, rv.DIFFERS["mixamo"])
    err = np.linalg.norm(skin(ch, m, backend="numpy")[0] - skin(native, m, backend="numpy")[0], axis=-1)
    # the skin that no arm bone moves is exact; the arms differ only by skinning the A-pose mesh
    arms = [native.skeleton.index(n) for n in native.skeleton.names if "Arm" in n or "Hand" in n]
    still = native.weights[:, arms].sum(1) == 0
    assert err[:, still].max() <= 1e-5 and np.median(err) <= 1e-5 and err.max() < 0.03


def test_topology_fallback_for_names_that_say_nothing(native, motion):
    renamed = dataclasses.replace(native, skeleton=dataclasses.replace(
        native.skeleton, names=tuple(f"joint{i:02d}" for i in range(len(native.skeleton)))))
    h = renamed.humanoid
    assert h.naming == "topology" and not h.missing
    for j, name in enumerate(native.skeleton.names):
        assert h.joint_map.get(f"joint{j:02d}") == name
    np.testing.assert_allclose(skin(renamed, motion, backend="numpy")[0], skin(native, motion, backend="numpy")[0],
                               atol=1e-6)


def test_a_foot_off_the_leg_chain_is_a_problem(native, motion):
    sk = native.skeleton
    parents = np.array(sk.parents)
    parents[sk.index("LeftFoot")] = sk.index("Hips")     # an IK target hanging off the hips
    h = recognise(dataclasses.replace(sk, parents=parents), native.weights)
    assert not h.missing and any("LeftFoot" in p for p in h.problems)
    odd = dataclasses.replace(native, skeleton=dataclasses.replace(sk, parents=parents))
    with pytest.raises(AomitsubaError, match="canonical motions cannot drive this rig"):
        skin(odd, motion)


def test_not_a_humanoid(tmp_path, motion):
    from _gltf_builder import build
    build(tmp_path / "tube.glb")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ch = load_character(str(tmp_path / "tube.glb"))
    assert ch.humanoid.naming == "none" and set(ch.humanoid.missing) == set(REQUIRED)
    with pytest.raises(AomitsubaError, match="not a recognised humanoid rig"):
        skin(ch, motion)
    # body parts: one region, so the part models still fit
    assert set(body_regions(ch)) == {1}


def test_character_info(rv, native, tmp_path, capsys):
    from typer.testing import CliRunner

    from aomitsuba.cli import app
    path = tmp_path / "m.glb"
    path.write_bytes(rv.variant_glb(native, "mixamo"))
    res = CliRunner().invoke(app, ["character", "info", str(path)])
    assert res.exit_code == 0, res.output
    assert "mixamo naming, rest pose T-pose" in res.output
    assert "mixamorig:LeftUpLeg" in res.output and "-> LeftUpLeg" in res.output
    assert "end bone" in res.output and "canonical motions (the CMU library, BVH files) drive it" in res.output
    res = CliRunner().invoke(app, ["character", "info", str(path), "--json"])
    info = json.loads(res.output[res.output.index("{"):])
    assert info["naming"] == "mixamo" and info["drivable"] and info["joint_map"]["mixamorig:Hips"] == "Hips"


def test_proxy_model_into_a_users_glb(rv, native, motion, tmp_path):
    """The default model, fitted on a Mixamo-named file, goes back into a copy of that file and
    reads back as the same model (the validator accepts the copy where it is installed)."""
    from aomitsuba.export.gltf_into import read_into, save_into
    from aomitsuba.export.validator import installed, validate_glb
    from aomitsuba.model import ProxyAO
    src = tmp_path / "user.glb"
    src.write_bytes(rv.variant_glb(native, "mixamo"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ch = load_character(str(src))
    x = skin_inputs(ch, motion)
    rng = np.random.default_rng(0)
    ao = np.clip(0.8 - 0.1 * rng.random((len(x), ch.n_vertices)), 0, 1).astype(np.float32)
    model = ProxyAO(ProxyRig.of(ch), ridge=1e-3, mirror=False, loss="squared").fit(x[:6], ao[:6])
    out = tmp_path / "user-ao.glb"
    save_into(model, str(src), out, "f32")
    back = read_into(out)
    np.testing.assert_allclose(back.predict(x), model.predict(x), atol=1e-5)
    if installed():
        assert not validate_glb(out)["issues"]["numErrors"]


def _sided_names(left_right):
    out = {}
    for canon, (left, right) in left_right.items():
        out["L" + canon if canon in ("HipJoint", "Thumb") else "Left" + canon] = left
        out["R" + canon if canon in ("HipJoint", "Thumb") else "Right" + canon] = right
    return out


BIPED = {"Hips": "Bip01 Pelvis", "LowerBack": "Bip01 Spine", "Spine": "Bip01 Spine1", "Spine1": "Bip01 Spine2",
         "Neck": "Bip01 Neck", "Neck1": "Bip01 Neck1", "Head": "Bip01 Head", **_sided_names({
             k: (f"Bip01 L {v}", f"Bip01 R {v}") for k, v in (
                 ("HipJoint", "HipJoint"), ("UpLeg", "Thigh"), ("Leg", "Calf"), ("Foot", "Foot"), ("ToeBase", "Toe0"),
                 ("Shoulder", "Clavicle"), ("Arm", "UpperArm"), ("ForeArm", "Forearm"), ("Hand", "Hand"))})}
DAZ = {"Hips": "hip", "LowerBack": "abdomenLower", "Spine": "abdomenUpper", "Spine1": "chestUpper",
       "Neck": "neckLower", "Neck1": "neckUpper", "Head": "head", **_sided_names({
           k: (f"l{v}", f"r{v}") for k, v in (
               ("HipJoint", "Pelvis"), ("UpLeg", "ThighBend"), ("Leg", "Shin"), ("Foot", "Foot"), ("ToeBase", "Toe"),
               ("Shoulder", "Collar"), ("Arm", "ShldrBend"), ("ForeArm", "ForearmBend"), ("Hand", "Hand"))})}


@pytest.mark.parametrize("names", [BIPED, DAZ], ids=["3ds-max-biped", "daz-genesis"])
def test_more_namings_by_their_tokens(native, names):
    """Namings with no table of their own (3ds Max Biped, DAZ Genesis) map by their tokens; DAZ's
    per-side pelvis bones above the thighs are left to follow the hip."""
    sk = native.skeleton
    h = recognise(dataclasses.replace(sk, names=tuple(names.get(n, n) for n in sk.names)), native.weights)
    assert not h.missing and not h.problems, (h.missing, h.problems)
    for joint in ("Hips", "LowerBack", "Spine", "Spine1", "Neck", "Head", "LeftUpLeg", "RightLeg", "LeftFoot",
                  "RightShoulder", "LeftArm", "RightForeArm", "LeftHand", "RightToeBase"):
        assert h.joint_map[names[joint]] == joint, joint


def test_a_bone_folded_into_its_parent(rv, native, motion, tmp_path):
    """export.rig's ``merge``: a rig with fewer bones (Mixamo's hand has no palm bone) poses as the
    original wherever the folded bone holds still, and its skin follows the parent."""
    from aomitsuba.export.rig import rig_glb_bytes
    ch = _load(tmp_path, rig_glb_bytes(native, merge=["LHipJoint", "RightToeBase"]))
    assert "LHipJoint" not in ch.skeleton.names and "RightToeBase" not in ch.skeleton.names
    assert ch.skeleton.parents[ch.skeleton.index("LeftUpLeg")] == ch.skeleton.index("Hips")
    for parent, folded in (("Hips", "LHipJoint"), ("RightFoot", "RightToeBase")):
        both = [native.skeleton.index(n) for n in (parent, folded)]
        np.testing.assert_allclose(ch.weights[:, ch.skeleton.index(parent)], native.weights[:, both].sum(1),
                                   atol=1e-6)
    m = rv.hold_still(motion, ["LHipJoint", "RightToeBase"])
    assert np.abs(skin(ch, m, backend="numpy")[0] - skin(native, m, backend="numpy")[0]).max() <= 1e-5
    with pytest.raises(AomitsubaError, match="no bones named"):
        rig_glb_bytes(native, merge=["NoSuchBone"])
    with pytest.raises(AomitsubaError, match="root"):
        rig_glb_bytes(native, merge=["Hips"])
