"""Skinned glTF 2.0 characters: the loader, their animations as native motions, bakes, and the
AO written back into the user's file. A small glb built here (tests/_gltf_builder.py) covers
everything; RobotExpressive.glb (../shared/characters) is used where present."""

from pathlib import Path

import numpy as np
import pytest
from _gltf_builder import HALF, SCALE, add_tpose_animation, bent, build, to_z_up

from aomitsuba.cli import main
from aomitsuba.errors import AomitsubaError, Note

ROBOT = Path(__file__).resolve().parents[2] / "shared" / "characters" / "RobotExpressive.glb"
needs_robot = pytest.mark.skipif(not ROBOT.is_file(), reason="../shared/characters/RobotExpressive.glb absent")


@pytest.fixture
def glb(tmp_path):
    path = tmp_path / "tube.glb"
    build(path)
    return path


def _load(path):
    from aomitsuba.character.gltf import read_gltf
    with pytest.warns(Note, match="normalized"):
        return read_gltf(str(path))


def _find(vertices, point):
    d = np.linalg.norm(vertices - point, axis=1)
    assert d.min() < 1e-6, f"no vertex at {point}"
    return int(np.argmin(d))


def test_loader_merges_welds_scales_and_normalizes(glb):
    ch, layout = _load(glb)
    # 2 primitives x 8 tube vertices (the y=1 rings coincide) + the 8-vertex cap: 12 + 8 welded
    assert len(layout.welded) == 24 and ch.n_vertices == 20
    assert len(ch.faces) == 10 + 10 + 12
    np.testing.assert_allclose(ch.weights.sum(1), 1, atol=1e-6)
    assert ch.skeleton.names == ("Base", "Middle", "Tip") and list(ch.skeleton.parents) == [-1, 0, 1]
    # the armature's scale 2 and Y up -> Z up: joints at z = 0, 2, 4, tails along +Z (glTF +Y)
    np.testing.assert_allclose(ch.skeleton.heads, [[0, 0, 0], [0, 0, 2], [0, 0, 4]], atol=1e-9)
    assert (ch.skeleton.tails[:, 2] > ch.skeleton.heads[:, 2]).all()
    corner = to_z_up([HALF, 2, HALF]) * SCALE
    v = _find(ch.vertices, corner)
    np.testing.assert_allclose(ch.weights[v], [0, 1, 0], atol=1e-6)      # Middle 2 -> 1
    seam = _find(ch.vertices, to_z_up([HALF, 1, HALF]) * SCALE)
    np.testing.assert_allclose(ch.weights[seam], [0.5, 0.5, 0], atol=1e-6)
    # the cap hangs under Tip (armature y = 2.5): rigid to it
    cap = _find(ch.vertices, to_z_up([0.1, 2.6, 0.1]) * SCALE)
    np.testing.assert_allclose(ch.weights[cap], [0, 0, 1])
    # every source vertex maps to a welded vertex at the same place
    assert layout.welded.max() == ch.n_vertices - 1 and np.array_equal(
        layout.welded[ch.source_indices], np.arange(ch.n_vertices))


def test_seam_is_closed_after_welding(glb):
    ch, _ = _load(glb)
    tube = ch.faces[(ch.weights[ch.faces].argmax(-1) < 2).all(1)]
    edges = np.sort(np.concatenate([tube[:, [0, 1]], tube[:, [1, 2]], tube[:, [2, 0]]]), 1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    assert (counts == 2).all()   # a closed surface: no edge on a seam is open


def test_animation_is_a_native_motion_that_poses_like_gltf(glb):
    from aomitsuba.motion.gltf import gltf_motion
    from aomitsuba.motion.retarget import skin
    ch, _ = _load(glb)
    m = gltf_motion(str(glb), fps=2)
    assert m.native and m.n_frames == 3 and set(m.labels) == {"Bend"} and m.parents == (-1, 0, 1)
    verts, _ = skin(ch, m, backend="numpy")
    for f, u in enumerate((0.0, 0.5, 1.0)):
        top = _find(ch.vertices, to_z_up([HALF, 2, HALF]) * SCALE)
        np.testing.assert_allclose(verts[f, top], to_z_up(bent([HALF, 2, HALF], u)) * SCALE, atol=1e-5)
        seam = _find(ch.vertices, to_z_up([HALF, 1, HALF]) * SCALE)
        want = 0.5 * (np.array([HALF, 1, HALF]) + bent([HALF, 1, HALF], u))
        np.testing.assert_allclose(verts[f, seam], to_z_up(want) * SCALE, atol=1e-5)
        # the cap rides on Tip, which also slides from 1 to 1.5 above Middle
        cap = _find(ch.vertices, to_z_up([0.1, 2.6, 0.1]) * SCALE)
        lift = np.array([0.1, 2.6 + 0.5 * u, 0.1])
        np.testing.assert_allclose(verts[f, cap], to_z_up(bent(lift, u)) * SCALE, atol=1e-5)
    drjit, _ = skin(ch, m)
    np.testing.assert_allclose(drjit, verts, atol=1e-5)


def test_native_motion_saves_and_features(glb, tmp_path):
    from aomitsuba.motion import Motion
    from aomitsuba.motion.features import pose_features
    from aomitsuba.motion.gltf import gltf_motion
    m = gltf_motion(str(glb), fps=4)
    m.save(tmp_path / "m.npz")
    back = Motion.load(tmp_path / "m.npz")
    assert back.parents == m.parents and np.array_equal(back.translations, m.translations)
    x = pose_features(m)
    assert x.shape == (5, 6 * 2 + 3 * 2)            # Middle, Tip: 6D rotations + head offsets
    assert np.ptp(x, 0).max() > 0.1                   # the bend moves them


def test_errors_are_one_line(tmp_path, capsys):
    flat = tmp_path / "rigid.glb"
    build(flat, skinned=False)
    two = tmp_path / "two.glb"
    build(two, scenes=2)
    out = tmp_path / "x.obj"
    assert main(["pose", "--character", str(flat), "--out", str(out)]) == 1
    assert "has no skinned mesh" in capsys.readouterr().err
    assert main(["pose", "--character", str(two), "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert "2 scenes" in err and "#INDEX" in err and len(err.strip().splitlines()) == 1
    assert not out.exists()
    assert main(["pose", "--character", f"{two}#other", "--out", str(out)]) == 0 and out.exists()
    bad = tmp_path / "bad.glb"
    bad.write_bytes(b"glTF garbage")
    assert main(["pose", "--character", str(bad), "--out", str(out)]) == 1
    import pygltflib as g
    draco = g.GLTF2().load(str(two))
    draco.extensionsUsed = draco.extensionsRequired = ["KHR_draco_mesh_compression"]
    draco.save_binary(str(tmp_path / "draco.glb"))
    capsys.readouterr()
    assert main(["pose", "--character", str(tmp_path / "draco.glb"), "--out", str(out)]) == 1
    assert "cannot decode" in capsys.readouterr().err
    with pytest.raises(AomitsubaError, match="no animation 'Run'"):
        from aomitsuba.motion.gltf import gltf_motion
        gltf_motion(str(glb_path(tmp_path)), ["Run"])


def glb_path(tmp_path):
    p = tmp_path / "again.glb"
    build(p)
    return p


def test_cli_import_bake_fit_export_into(glb, tmp_path, capsys):
    from aomitsuba.bake.dataset import Dataset
    from aomitsuba.export.gltf_into import read_into
    from aomitsuba.export.validator import installed, validate_glb
    from aomitsuba.model.io import load_model
    mfile = tmp_path / "bend.npz"
    assert main(["motion", "import", str(glb), "--fps", "8", "--out", str(mfile)]) == 0
    assert "9 frames" in capsys.readouterr().out
    ds = tmp_path / "ds.zarr"
    assert main(["bake", "--character", str(glb), "--motion", str(mfile), "--spp", "16",
                 "--out", str(ds)]) == 0
    d = Dataset.open(ds)
    assert d.ao.shape == (9, 20) and d.attrs["parents"] == [-1, 0, 1]
    (motion,) = d.motions()                        # the dataset re-poses its native frames
    np.testing.assert_array_equal(motion.translations, np.load(mfile)["translations"])
    model = tmp_path / "m.npz"
    assert main(["fit", str(ds), "--clusters", "2", "--dims", "2", "--out", str(model)]) == 0
    out = tmp_path / "tube_ao.glb"
    assert main(["export", str(model), "--format", "gltf", "--into", str(glb), "--out", str(out),
                 "--normalize-weights"] + (["--validate"] if installed() else [])) == 0
    back = read_into(out)
    fitted = load_model(model)
    np.testing.assert_array_equal(back.predict(d.features), fitted.predict(d.features))
    import pygltflib as g
    src, dst = g.GLTF2().load(str(glb)), g.GLTF2().load(str(out))
    for key in ("materials", "textures", "images", "skins", "animations", "nodes", "scenes"):
        assert [x.to_dict() for x in getattr(src, key)] == [x.to_dict() for x in getattr(dst, key)], key
    assert dst.meshes[0].primitives[1].targets == src.meshes[0].primitives[1].targets
    assert dst.meshes[0].primitives[1].attributes._AO_COEF0 is not None
    if installed():
        assert validate_glb(out)["issues"]["numErrors"] == 0
    other = tmp_path / "wide.glb"
    build(other, width=1.5)                        # another character: refused, nothing written
    assert main(["export", str(model), "--format", "gltf", "--into", str(other),
                 "--out", str(tmp_path / "no.glb")]) == 1
    assert "is not the one the model was fitted on" in capsys.readouterr().err
    assert not (tmp_path / "no.glb").exists()


def test_makehuman_round_trip(makehuman, tmp_path):
    """MakeHuman written as a skinned glb (export.gltf: top-4 weights) with its T-pose as an
    animation frame, loaded back through the glTF path (a character TOML naming that frame):
    the same posed vertices as the native path with the same top-4 weights, and the same AO."""
    import dataclasses

    from aomitsuba.bake.ao import vertex_ao
    from aomitsuba.character import load_character
    from aomitsuba.character.skinning import top_influences
    from aomitsuba.export.gltf import save_glb
    from aomitsuba.model.baselines import StaticAO
    from aomitsuba.motion.cmu import cmu_library
    from aomitsuba.motion.retarget import skin
    from aomitsuba.motion.synth import synthesize
    mh = makehuman
    V = mh.n_vertices
    save_glb(StaticAO().fit(np.zeros((2, 1), np.float32), np.full((2, V), 0.5, np.float32)), mh,
             tmp_path / "bare.glb")
    add_tpose_animation(tmp_path / "bare.glb", mh, tmp_path / "mh.glb")
    (tmp_path / "mh.toml").write_text('gltf = "mh.glb"\ntpose = "TPose:0"\n')
    back = load_character(str(tmp_path / "mh.toml"))
    assert back.n_vertices == V and np.array_equal(back.faces, mh.faces)
    assert back.skeleton.names == mh.skeleton.names
    idx, w = top_influences(mh.weights, 4)
    top4 = np.zeros(mh.weights.shape)
    np.add.at(top4, (np.arange(V)[:, None], idx), w)
    native = dataclasses.replace(mh, weights=(top4 / top4.sum(1, keepdims=True)).astype(np.float32))
    for motion in (synthesize(40, 0).subset(slice(0, 40, 8)), cmu_library(["1"], None, 1.0).subset(slice(0, 4))):
        a, na = skin(native, motion)
        b, nb = skin(back, motion)
        assert np.abs(a - b).max() <= 1e-5
    # the same bones under other names, driven by CMU-named motions through a joint map
    import pygltflib as g
    gl = g.GLTF2().load(str(tmp_path / "mh.glb"))
    for node in gl.nodes[:len(mh.skeleton)]:
        node.name = "rig_" + node.name
    gl.save_binary(str(tmp_path / "renamed.glb"))
    table = "\n".join(f'rig_{n} = "{n}"' for n in mh.skeleton.names)
    (tmp_path / "renamed.toml").write_text(f'gltf = "renamed.glb"\ntpose = "TPose:0"\n[joint_map]\n{table}\n')
    renamed = load_character(str(tmp_path / "renamed.toml"))
    assert renamed.skeleton.names[0].startswith("rig_")
    assert np.abs(skin(renamed, motion)[0] - a).max() <= 1e-5
    (tmp_path / "bad.toml").write_text('gltf = "renamed.glb"\n[joint_map]\nrig_Hips = "Pelvis"\n')
    with pytest.raises(AomitsubaError, match="'Pelvis'.*not a canonical"):
        skin(load_character(str(tmp_path / "bad.toml")), motion)
    same = []
    for i in range(len(a)):
        x, _ = vertex_ao(a[i], na[i], mh.faces, 32, seed=0, frame_key=i)
        y, _ = vertex_ao(b[i], nb[i], back.faces, 32, seed=0, frame_key=i)
        assert np.abs(x - y).max() <= 1 / 32 + 1e-6     # at most one of 32 rays differs
        same.append((x == y).mean())
    assert np.mean(same) > 0.999                      # and almost every vertex is bit-identical


@needs_robot
def test_robot_is_recognised_but_the_library_cannot_drive_its_ik_feet():
    from aomitsuba.character import load_character
    from aomitsuba.motion.cmu import cmu_library
    from aomitsuba.motion.retarget import skin
    with pytest.warns(Note):
        ch = load_character(str(ROBOT))
    h = ch.humanoid
    assert h.naming == "blender" and h.rest == "A-pose" and not h.missing
    assert h.joint_map["UpperLeg.L"] == "LeftUpLeg" and h.joint_map["Body"] == "Hips"
    assert h.ignored["PoleTarget.L"] == "IK/control" and any("Foot.L" in p for p in h.problems)
    with pytest.raises(AomitsubaError, match="Foot"):
        skin(ch, cmu_library((3,), fps=1).subset(slice(0, 2)))


@needs_robot
def test_robot_loads_and_poses_like_its_file():
    from aomitsuba.character.gltf import read_gltf
    from aomitsuba.motion.gltf import gltf_motion
    from aomitsuba.motion.retarget import skin
    with pytest.warns(Note, match=r"sum to 1\.\.1\.75"):
        ch, layout = read_gltf(str(ROBOT))
    assert len(layout.welded) == 7214 and len(ch.skeleton) == 43
    assert 4.0 < np.ptp(ch.vertices[:, 2]) < 5.0     # mm positions x 100: a 4.5 m robot, upright
    with pytest.warns(Note, match="morph target weights"):
        m = gltf_motion(str(ROBOT), fps=5)
    assert len(set(m.labels)) == 14 and len(np.unique(m.sequence)) == 14
    verts, _ = skin(ch, m.subset(slice(0, 40, 7)), backend="numpy")
    assert np.isfinite(verts).all() and np.abs(verts - ch.vertices).max() > 0.05


@needs_robot
def test_robot_end_to_end_on_a_few_frames(tmp_path):
    """The committed report's pipeline (experiments.robot) at 2 fps and 16 spp."""
    from aomitsuba.export.validator import installed
    from experiments.robot import TEST_ANIMATIONS, run
    with pytest.warns(Note):
        f = run(ROBOT, tmp_path, tmp_path, spp=16, fps=2.0, validate=False)
    assert f["vertices"] == 1820 and f["joints"] == 43 and len(f["animations"]) == 14
    assert f["test_frames"] == sum(f["animations"][a] for a in TEST_ANIMATIONS)
    assert f["frames"] == f["test_frames"] + f["train_frames"] == f["frames_baked_this_run"]
    assert set(f["models"]) == {"static", "global linear", "clustered K=5 D=5", "proxy (the default)"}
    for e in f["exports"].values():
        assert e["kept"]["animations"] == 14 and e["kept"]["skins"] == 2 and e["morph_targets"] == 9
    if installed():
        assert f["exports"]["f16"]["validator"].startswith("0 errors")   # --normalize-weights
