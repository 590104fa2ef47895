"""The per-frame host step (aomitsuba/export/host_step.py, the reference an engine ports): from the
skeleton's bone matrices, as a glTF engine holds them at a motion's keyframes, it gives the Python
model's own inputs (skin inputs, pose features, blend uniforms), it feeds the GLSL shaders, and
`export --format glsl` writes it as a standalone file."""

import subprocess
import sys
import warnings

import _viewer as vw
import numpy as np
import pytest

from aomitsuba.export import animation as an
from aomitsuba.export import glsl, host
from aomitsuba.export import host_step as hs
from aomitsuba.export import proxy as px
from aomitsuba.export import quantize as qz
from aomitsuba.model.spheres import skin_inputs
from aomitsuba.motion import retarget
from aomitsuba.motion.features import pose_features


def _bones(ch, m):
    """[F,J,4,4]: the bones' world matrices at the motion's keyframes, read back from the glTF
    animation the way a viewer evaluates it (the step's input)."""
    rot, root, moved = retarget.pose(ch, m)
    return host.bone_matrices(ch, an.character_animation(ch, rot, root, m.fps, local_translations=moved))


def _constant_columns(lay) -> np.ndarray:
    b = lay["blocks"][lay["blocks"][:, 0] == hs.CONSTANT]
    return np.concatenate([np.arange(c, c + w) for _, _, _, c, w in b]) if len(b) else np.zeros(0, int)


def test_proxy_step_gives_the_skin_inputs_and_spheres():
    ch, m = vw.character(), vw.motion()
    model = vw.model("proxy")
    lay = host.layout(model, ch)
    out = [hs.proxy_step(lay, b) for b in _bones(ch, m)]
    x = np.stack([o["skin_inputs"] for o in out])
    want = skin_inputs(ch, m)
    assert np.abs(x - want).max() < 1e-5
    u = px.frame_uniforms(model.rig_, want)
    assert np.abs(np.stack([o["ao_spheres"] for o in out]) - u["ao_spheres"]).max() < 1e-5
    assert np.abs(np.stack([o["ao_bones"] for o in out]) - u["ao_bones"]).max() < 1e-5
    assert np.abs(model.predict(x) - model.predict(want)).max() < 1e-4
    assert np.ptp(x, axis=0).max() > 0.3                      # the frames differ: a real check


@pytest.mark.parametrize("kind", ["clustered", "regional", "nearest"])
def test_clustered_step_gives_the_pose_features_and_blend_uniforms(kind):
    """On the procedural character (no finger bones) every feature a bone shows is the motion's;
    the fingers' are the training mean; the uniforms are the model's own blending of them."""
    ch, m = vw.character(), vw.motion()
    model = vw.model(kind)
    lay = host.layout(model, ch, m)
    out = [hs.clustered_step(lay, b) for b in _bones(ch, m)]
    x = np.stack([o["features"] for o in out])
    want = pose_features(m)
    hidden = _constant_columns(lay)
    assert len(hidden) == 6 * 6                                # 6 finger and thumb joints
    seen = np.setdiff1d(np.arange(want.shape[1]), hidden)
    assert np.abs(x[:, seen] - want[:, seen]).max() < 1e-5
    assert np.array_equal(x[:, hidden], np.broadcast_to(model.feature_mean_[hidden] if kind != "regional"
                                                        else model.region_feature_mean_[0][hidden], x[:, hidden].shape))
    assert np.abs(x[:, hidden] - want[:, hidden]).max() > 0.05  # the motion moves them, the rig cannot
    u = glsl.frame_uniforms(model, x)
    for name in u:
        got = np.stack([o[name] for o in out])
        assert np.array_equal(got, u[name]) if name == "ao_cluster" else np.abs(got - u[name]).max() < 1e-5
    assert len(np.unique(u["ao_cluster"][:, 0])) > 1           # the nearest cluster changes over the motion


def test_makehuman_with_cmu_motion_is_exact_and_needs_the_rest_corrections(makehuman):
    """Every canonical joint has a bone on MakeHuman: all features are the motion's, with a ground
    too; the CMU clips' rest directions matter (without the reference motion the limbs are off)."""
    from aomitsuba.model import ClusteredAO
    from aomitsuba.motion.cmu import cmu_library
    m = cmu_library(subjects=[3], fps=10).subset(slice(0, 30))
    bones = _bones(makehuman, m)
    rng = np.random.default_rng(0)
    for with_root in (False, True):
        x = pose_features(m, with_root=with_root)
        model = ClusteredAO(n_clusters=3, n_dims=2, n_init=1).fit(x, rng.random((len(x), 30)).astype(np.float32))
        lay = host.layout(model, makehuman, m)
        assert bool(lay["with_root"]) == with_root and len(_constant_columns(lay)) == 0
        got = np.stack([hs.pose_features(lay, b) for b in bones])
        assert np.abs(got - x).max() < 1e-5
        plain = host.layout(model, makehuman)                  # no reference motion: identity corrections
        off = np.stack([hs.pose_features(plain, b) for b in bones])
        assert np.abs(off - x).max() > 0.05


def test_native_features_of_a_gltf_characters_own_clip(tmp_path):
    """A glTF character over its own animation (joints that translate): rotations, head offsets
    and, with a ground, the root's tilt and height; the layout is the same without the motion."""
    from _gltf_builder import build

    from aomitsuba.character import load_character
    from aomitsuba.model import ClusteredAO
    from aomitsuba.motion.gltf import gltf_motion
    build(tmp_path / "tube.glb")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")   # the weights-normalized note
        ch = load_character(str(tmp_path / "tube.glb"))
    m = gltf_motion(str(tmp_path / "tube.glb"), fps=8)
    bones = _bones(ch, m)
    for with_root in (False, True):
        x = pose_features(m, with_root=with_root)
        model = ClusteredAO(n_clusters=2, n_dims=2, n_init=1).fit(
            x, np.random.default_rng(1).random((len(x), ch.n_vertices)).astype(np.float32))
        for ref in (m, None):
            lay = host.layout(model, ch, ref)
            assert bool(lay["native"]) and (lay["blocks"][:, 0] == hs.OFFSET).any()
            got = np.stack([hs.pose_features(lay, b) for b in bones])
            assert np.abs(got - x).max() < 1e-5


def test_the_host_step_feeds_the_glsl_shaders():
    """The uniforms of the step, on the bones alone, run through the exported shaders (moderngl,
    EGL) give the Python model's AO on the motion's features / skin inputs."""
    ch, m = vw.character(), vw.motion()
    bones = _bones(ch, m)[::6]
    cm = vw.model("regional")
    lay = host.layout(cm, ch, m)
    steps = [hs.clustered_step(lay, b) for b in bones]
    uniforms = {k: np.stack([s[k] for s in steps]) for k in ("ao_cluster", "ao_weight", "ao_y")}
    q = qz.quantize(cm.coef_, cm.static_mask_, "f32", "column", region=cm.region_)
    src = glsl.shader_source(q, glsl.n_active(cm), cm.n_regions)
    gpu = glsl.run_shader(src, glsl.shader_buffers(q, glsl.region_buffer(cm)), uniforms, ch.n_vertices)
    assert np.abs(gpu - cm.predict(np.stack([s["features"] for s in steps]))).max() < 1e-4
    pm = vw.model("proxy")
    lay = host.layout(pm, ch)
    steps = [hs.proxy_step(lay, b) for b in bones]
    uniforms = {k: np.stack([s[k] for s in steps]) for k in ("ao_bones", "ao_spheres")}
    q = px.quantize(pm, "f32")
    gpu = glsl.run_shader(px.shader_source(q, pm.rig_), px.shader_buffers(q, pm.rig_), uniforms, ch.n_vertices)
    want = pm.predict(skin_inputs(ch, m)[::6])
    assert np.abs(gpu - want).max() < 1e-4 and np.ptp(want) > 0.2


@pytest.mark.parametrize("kind", ["clustered", "proxy"])
def test_glsl_export_writes_a_standalone_host_step(tmp_path, kind):
    """`export --format glsl` writes NAME_host.py and NAME.host.npz beside the shader; run alone
    (python -I, only numpy importable from aomitsuba's point of view: it imports nothing else),
    on bone matrices in a file, it prints the model's inputs."""
    from aomitsuba.export.exporter import export
    ch, m = vw.character(), vw.motion()
    model = vw.model(kind)
    res = export(model, tmp_path / "ao.glsl", "glsl", "f16", reference=m)
    assert not res.notes
    names = sorted(p.rsplit("/", 1)[1] for p in res.files)
    assert names == ["ao.aoz", "ao.glsl", "ao.host.npz", "ao_host.py"]
    bones = _bones(ch, m)[[3, 40]]
    np.save(tmp_path / "bones.npy", bones)
    key = "skin_inputs" if kind == "proxy" else "features"
    code = ("import sys, numpy as np, ao_host as h; lay = h.load_layout('ao.host.npz'); "
            f"out = [h.step(lay, b)[{key!r}] for b in np.load('bones.npy')]; np.save('out.npy', np.stack(out)); "
            "print(sorted(m for m in sys.modules if m.startswith('aomitsuba')))")
    p = subprocess.run([sys.executable, "-I", "-c", "import sys; sys.path.insert(0, '.'); " + code],
                       cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == "[]"
    got = np.load(tmp_path / "out.npy")
    lay = host.layout(model, ch, m)
    want = np.stack([hs.step(lay, b)[key] for b in bones])
    assert np.array_equal(got, want)
    direct = skin_inputs(ch, m)[[3, 40]] if kind == "proxy" else None
    if direct is not None:
        assert np.abs(got - direct).max() < 1e-5


def test_glsl_export_without_a_character_says_why_no_host_step(tmp_path):
    from _export_data import fitted

    from aomitsuba.export.exporter import export
    model = fitted()[0]
    res = export(model, tmp_path / "s.glsl", "glsl", "f32")
    assert len(res.notes) == 1 and "no host step written" in res.notes[0] and "character" in res.notes[0]
    assert not (tmp_path / "s.host.npz").exists() and (tmp_path / "s.glsl").is_file()


def test_a_model_whose_features_are_no_pose_of_the_rig_gets_no_layout():
    """Features of another size than the rig's canonical or own joints give: a one-line error
    naming the sizes, and a .glb without the host block (the page then says why it cannot update)."""
    import pygltflib
    from _export_data import fitted

    from aomitsuba.errors import AomitsubaError
    from aomitsuba.export import gltf
    ch = vw.character()
    model = fitted(n_vertices=ch.n_vertices)[0]
    with pytest.raises(AomitsubaError, match=r"pose features are neither canonical \(180 or 187\)"):
        host.layout(model, ch)
    doc = pygltflib.GLTF2().load_from_bytes(gltf.glb_bytes(model, ch, "f16"))
    assert "host" not in doc.meshes[0].extras["aomitsuba"]
    good = pygltflib.GLTF2().load_from_bytes(gltf.glb_bytes(vw.model("clustered"), ch, "f16"))
    assert set(good.meshes[0].extras["aomitsuba"]["host"]["arrays"]) == set(host.GLTF_ARRAYS)
