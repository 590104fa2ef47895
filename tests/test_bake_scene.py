"""Scene files, cameras relative to the posed character, and the reference AO render."""

import subprocess
import sys

import numpy as np
import pytest

from aomitsuba.bake.scene import load_motion, load_scene
from aomitsuba.character import load_character
from aomitsuba.errors import AomitsubaError

CAMERAS = {"front", "side", "three_quarter", "armpit", "knee", "crotch"}


@pytest.mark.parametrize("name", ["makehuman", "procedural"])
def test_shipped_scenes_load(name):
    s = load_scene(name)
    assert s.character == name and set(s.cameras) == CAMERAS
    assert s.bake["spp"] > 0 and len(s.motions) >= 1


def test_default_library_and_small_scene():
    assert load_scene("makehuman").motions[0]["synth"]["frames"] == 4130
    small = load_scene("procedural")
    assert small.motions[0]["synth"]["frames"] <= 500 and small.bake["spp"] <= 128


@pytest.mark.parametrize("text, match", [
    ('character = "procedural"\n', "missing 'motions'"),
    ('character = "procedural"\nmotions = 3\n', "motions must be a non-empty array"),
    ('character = "procedural"\n[[motions]]\nsynth = {frames = 10}\nfile = "x.npz"\n', "exactly one of"),
    ('character = "procedural"\ncolour = 1\n[[motions]]\nsynth = {}\n', "unknown key 'colour'"),
    ('character = "procedural"\n[[motions]]\nsynth = {}\n[bake]\nspp = -4\n', "spp must be positive"),
    ('character = "procedural"\n[[motions]]\nsynth = {}\n[bake]\nspp = "many"\n', "spp must be an integer"),
    ('character = "procedural"\n[[motions]]\nsynth = {}\n[cameras.a]\ntarget = "Head"\n', "missing 'direction'"),
    ('character = "procedural"\n[[motions]]\nsynth = {}\n[cameras.a]\ntarget = "Head"\n'
     'direction = [0, 0]\ndistance = 1\n', "direction must be 3 numbers"),
    ('character = "procedural"\n[[motions]]\nsynth = {}\n[cameras.a]\ntarget = "Head"\n'
     'direction = [0, -1, 0]\ndistance = 1\nfov = 200\n', "fov must be in"),
    ('character = \n', "invalid TOML"),
])
def test_bad_scene_files(tmp_path, text, match):
    p = tmp_path / "s.toml"
    p.write_text(text)
    with pytest.raises(AomitsubaError, match=match) as e:
        load_scene(p)
    assert str(p) in str(e.value)


def test_error_names_the_line(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text('character = "procedural"\n[[motions]]\nsynth = {}\n[bake]\nseed = 1\nspp = 0\n')
    with pytest.raises(AomitsubaError, match=r"s.toml:6: bake.spp must be positive"):
        load_scene(p)


def test_unknown_scene_lists_known():
    with pytest.raises(AomitsubaError, match="known scenes: .*makehuman.*procedural"):
        load_scene("nowhere")


def test_motion_specs(tmp_path):
    m = load_motion("synth:40:3")
    assert m.n_frames == 40
    m.save(tmp_path / "m.npz")
    assert load_motion(str(tmp_path / "m.npz")).n_frames == 40
    for bad, match in (("synth:x", "synth\\[:FRAMES"), ("synth:1:2:3", "synth\\[:FRAMES"),
                       (str(tmp_path / "no.npz"), "no such motion file"),
                       (str(tmp_path / "no.bvh"), "no such BVH file")):
        with pytest.raises(AomitsubaError, match=match):
            load_motion(bad)


def test_cameras_follow_the_character():
    """Cameras resolve against the posed character: the target moves and turns with it."""
    c = load_character("procedural")
    s = load_scene("procedural")
    m = load_motion("synth:200:0")
    names = c.skeleton.names
    for f in (0, 150):
        from aomitsuba.character.kinematics import forward_kinematics
        from aomitsuba.motion import retarget
        mm = m.subset([f])
        g = forward_kinematics(c.skeleton, retarget.local_rotations(c, mm), retarget.root_translation(c, mm))[0]
        arm = s.camera("armpit").resolve(c, m, f)
        head = g[names.index("LeftArm"), :3, 3]
        spec = s.camera("armpit")
        assert abs(np.linalg.norm(np.asarray(arm.target) - head) - np.linalg.norm(spec.offset)) < 1e-9
        assert abs(np.linalg.norm(np.subtract(arm.eye, arm.target)) - spec.distance) < 1e-9
        front = s.camera("front").resolve(c, m, f)
        # the front camera is in front of the character: along the hips' facing direction (-Y turned)
        hips_fwd = (g[names.index("Hips"), :3, :3] @ np.linalg.inv(c.skeleton.rest_matrices[names.index("Hips")][:3, :3]) @ [0, -1, 0])
        view = np.subtract(front.eye, front.target)
        assert np.dot(view[:2], hips_fwd[:2]) / np.linalg.norm(view[:2]) / np.linalg.norm(hips_fwd[:2]) > 0.8
    with pytest.raises(AomitsubaError, match="no bone"):
        from aomitsuba.bake.scene import CameraSpec
        CameraSpec("x", ("Tail",), (0, -1, 0), 1.0).resolve(c, m, 0)
    with pytest.raises(AomitsubaError, match="out of range"):
        s.camera("front").resolve(c, m, 500)


def test_pixel_ao_is_point_ao_at_the_pixel():
    """The integrator and the vertex bake are one estimator: at each pixel's surface point
    (and shading normal) point_ao gives the same distribution, so the per-pixel differences
    have zero mean and the spread the two standard errors predict."""
    import mitsuba as mi

    from aomitsuba.bake import ao
    from aomitsuba.bake.image import mesh_scene, render_mesh_ao
    from aomitsuba.motion.retarget import skin
    c, s, m = load_character("procedural"), load_scene("procedural"), load_motion("synth:60")
    v, n = skin(c, m, frames=[30])
    cam = s.camera("armpit").resolve(c, m, 30, v[0])
    eps = ao.mesh_epsilon(c.vertices)
    img, se = render_mesh_ao(v[0], n[0], c.faces, cam, 64, epsilon=eps)
    scene, sensor = mesh_scene(v[0], n[0], c.faces, cam)
    aov = np.array(mi.render(scene, sensor=sensor, integrator=mi.load_dict(
        {"type": "aov", "aovs": "p:position,nn:sh_normal,ng:geo_normal"})))
    fg = np.isfinite(img)
    p, nn, ng = aov[..., 0:3][fg], aov[..., 3:6][fg], aov[..., 6:9][fg]
    nn /= np.linalg.norm(nn, axis=1, keepdims=True)
    back = np.einsum("ij,ij->i", ng, p - np.asarray(cam.eye)) > 0   # seen from behind (the pose
    nn[back] *= -1                                                  # interpenetrates): flipped
    a, sa = ao.point_ao(scene, p, nn, 64, seed=123, epsilon=eps)
    d, sd = img[fg] - a, np.sqrt(se[fg] ** 2 + sa ** 2)
    assert fg.sum() > 2000
    assert abs(d.mean()) < 4 * np.sqrt(np.sum(sd ** 2)) / d.size
    assert 0.8 < np.sqrt(np.mean(d ** 2) / np.mean(sd ** 2)) < 1.25


def test_render_cli_writes_exr_and_png(tmp_path):
    """`aomitsuba render`: float EXR (Y = AO, NaN background, A = 0 there) plus a PNG."""
    from aomitsuba.bake.image import read_ao_exr
    out = tmp_path / "front.exr"
    r = subprocess.run([sys.executable, "-m", "aomitsuba", "render", "--character", "procedural",
                        "--motion", "synth:60", "--frame", "20", "--camera", "three_quarter",
                        "--spp", "64", "--out", str(out)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    img, se = read_ao_exr(out)
    assert (tmp_path / "front.png").exists()
    fg = np.isfinite(img)
    assert 0.05 < fg.mean() < 0.6 and np.all((img[fg] >= 0) & (img[fg] <= 1))
    assert np.all(np.isnan(se[~fg])) and np.all(se[fg] >= 0)
    import OpenImageIO as oiio
    buf = oiio.ImageBuf(str(out))
    assert list(buf.spec().channelnames) == ["Y", "A", "std_error"]
    alpha = buf.get_pixels(oiio.FLOAT)[..., 1]
    assert np.array_equal(alpha > 0, fg)
    assert 0.75 < float(np.nanmean(img)) < 0.98


def test_render_bad_input(tmp_path):
    r = subprocess.run([sys.executable, "-m", "aomitsuba", "render", "--character", "procedural",
                        "--motion", "synth:60", "--frame", "99", "--camera", "front", "--spp", "16",
                        "--out", str(tmp_path / "x.exr")], capture_output=True, text=True)
    assert r.returncode == 1 and "out of range" in r.stderr and "Traceback" not in r.stderr
    r = subprocess.run([sys.executable, "-m", "aomitsuba", "render", "--character", "procedural",
                        "--motion", "synth:60", "--frame", "9", "--camera", "elbow", "--spp", "16",
                        "--out", str(tmp_path / "x.exr")], capture_output=True, text=True)
    assert r.returncode == 1 and "no camera 'elbow'" in r.stderr
