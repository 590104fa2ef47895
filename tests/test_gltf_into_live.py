"""A user's own glTF file with the AO model written into it (``export --into``) plays live: the
host layout save_into writes gives the model's inputs from the file's bone matrices, and in
headless Chromium (three.js's AnimationMixer on the file's own clips) AOModel.fromGLTF drives
the AO of every primitive from the skeleton, equal to the Python model's prediction on the
page's own bone matrices.

The file: the procedural character as a Mixamo-named glb (centimetres under a 0.01 armature,
scripts/rig_variants.py), its one primitive split in two (the loader welds the seam; the
coefficients go back per source vertex), the second one's normals bent off the surface (hard
normals: the AO is the welded skin's, whatever the file's shading normals), with two animations
of its own; its mesh node beside the armature (the vertex frame is centimetres, the mesh frame
metres) or under it (both centimetres)."""

import shutil
import warnings
from functools import lru_cache
from pathlib import Path

import _viewer as vw
import numpy as np
import pygltflib as g
import pytest
from _scripts import load_script

from aomitsuba.export import host
from aomitsuba.export import host_step as hs
from aomitsuba.export.gltf_into import read_into, read_layout, save_into

pytest_plugins = ["_browser"]   # the chromium and browser fixtures, the console-error check

BOUND = 2e-3
FPS = 8
TURNS = [("bow", "mixamorig:Spine1", (1, 0, 0), 40), ("wave", "mixamorig:LeftArm", (0, 0, 1), 60)]


def _split(src: Path, out: Path, under: bool) -> None:
    """``src`` with its one primitive split into two (faces halved, each half's vertices its
    own: the seam's are duplicated), the second's normals bent by up to ~35 degrees, and
    (``under``) the mesh node moved under the armature node."""
    from aomitsuba.character.gltf_file import GltfFile
    from aomitsuba.export.gltf import Blob
    f = GltfFile(src)
    gl = g.GLTF2().load(str(src))
    prim = gl.meshes[0].primitives[0]
    names = ("POSITION", "NORMAL", "JOINTS_0", "WEIGHTS_0")
    data = {n: f.accessor(getattr(prim.attributes, n)) for n in names}
    kinds = {n: gl.accessors[getattr(prim.attributes, n)].componentType for n in names}
    faces = f.accessor(prim.indices).reshape(-1, 3)
    blob = Blob(gl)
    blob.data = bytearray(gl.binary_blob())
    parts = []
    rng = np.random.default_rng(3)
    for k, half in enumerate((faces[: len(faces) // 2], faces[len(faces) // 2:])):
        used, local = np.unique(half, return_inverse=True)
        attrs = {}
        if k == 1:
            bent = data["NORMAL"][used] + 0.6 * rng.uniform(-1, 1, (len(used), 3))
            data["NORMAL"][used] = bent / np.linalg.norm(bent, axis=1, keepdims=True)
        for n in names:
            a = data[n][used].astype({5126: np.float32, 5121: np.uint8, 5123: np.uint16}[kinds[n]])
            attrs[n] = blob.accessor(a, kinds[n], "VEC3" if n in ("POSITION", "NORMAL") else "VEC4", 34962,
                                     minmax=n == "POSITION")
        idx = blob.accessor(local.reshape(-1).astype(np.uint32), 5125, "SCALAR", 34963)
        parts.append(g.Primitive(attributes=g.Attributes(**attrs), indices=idx, mode=4))
    gl.meshes[0].primitives = parts
    if under:
        mesh_node = next(i for i, n in enumerate(gl.nodes) if n.mesh is not None)
        arm = next(i for i, n in enumerate(gl.nodes) if n.name == "Armature")
        gl.scenes[0].nodes = [n for n in gl.scenes[0].nodes if n != mesh_node]
        gl.nodes[arm].children = [*gl.nodes[arm].children, mesh_node]
    gl.buffers[0].byteLength = len(blob.data)
    gl.set_binary_blob(bytes(blob.data))
    gl.save_binary(str(out))


@lru_cache(maxsize=None)
def _user(folder: str, under: bool):
    """(user.glb, character, its own motion, models by kind) in ``folder``."""
    from _gltf_builder import add_turn_animations

    from aomitsuba.character import load_character
    from aomitsuba.character.procedural import build_procedural
    from aomitsuba.model import ClusteredAO, ProxyAO
    from aomitsuba.model.spheres import ProxyRig, skin_inputs
    from aomitsuba.motion.features import pose_features
    from aomitsuba.motion.gltf import gltf_motion
    rv = load_script("rig_variants")
    d = Path(folder)
    (d / "variant.glb").write_bytes(rv.variant_glb(build_procedural(), "mixamo"))
    _split(d / "variant.glb", d / "split.glb", under)
    add_turn_animations(d / "split.glb", d / "user.glb", TURNS)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ch = load_character(str(d / "user.glb"))
    m = gltf_motion(str(d / "user.glb"), fps=FPS)
    meta = {"character": ch.name, "character_hash": ch.content_hash}
    x = skin_inputs(ch, m)
    proxy = ProxyAO(ProxyRig.of(ch, vertices_per_sphere=300), ridge=1e-3).fit(x, vw.fake_ao(x, ch.n_vertices))
    f = pose_features(m)
    clustered = ClusteredAO(n_clusters=2, n_dims=2, n_init=1).fit(f, vw.fake_ao(f, ch.n_vertices))
    proxy.meta_ = clustered.meta_ = meta
    return d / "user.glb", ch, m, {"proxy": proxy, "clustered": clustered}


@pytest.fixture(scope="module", params=["beside", "under-armature"])
def user(tmp_path_factory, request):
    return _user(str(tmp_path_factory.mktemp("user")), request.param == "under-armature")


def _file_bones(path, m) -> np.ndarray:
    """[F,J,4,4] the joint nodes' world matrices (scene frame, the file's scales) at the motion's
    frames, sampled from the file's own animations: what an engine's skeleton holds there."""
    from aomitsuba.character.gltf_anim import animated_world
    from aomitsuba.character.gltf_file import GltfFile
    f = GltfFile(path)
    joints = g.GLTF2().load_binary(str(path)).extras["aomitsuba"]["into"]["joint_nodes"]
    out = []
    for anim in f.doc.animations:
        n = int(np.floor(1.0 * FPS + 1e-6)) + 1              # each clip lasts 1 s
        world, _ = animated_world(f, f.scene_roots(None), anim, np.arange(n) / FPS)
        out.append(np.stack([world[j] for j in joints], 1))
    return np.concatenate(out)


@pytest.mark.parametrize("kind", ["proxy", "clustered"])
def test_the_into_files_host_layout_gives_the_models_inputs(user, tmp_path, kind):
    """From the file's bone matrices (cm under a 0.01 armature), the layout save_into wrote gives
    the skin inputs / pose features the model was fitted on, so the prediction is the model's."""
    from aomitsuba.model.spheres import skin_inputs
    from aomitsuba.motion.features import pose_features
    src, ch, m, models = user
    out = tmp_path / "user_ao.glb"
    save_into(models[kind], str(src), out, "f32")
    lay = read_layout(out)
    assert lay["kind"] == kind and list(lay["bone_names"]) == list(ch.skeleton.names)
    bones = _file_bones(out, m)
    assert len(bones) == m.n_frames
    key = "skin_inputs" if kind == "proxy" else "features"
    got = np.stack([hs.step(lay, b)[key] for b in bones])
    want = skin_inputs(ch, m) if kind == "proxy" else pose_features(m)
    assert np.abs(got - want).max() < 1e-5
    assert np.ptp(want, axis=0).max() > 0.3                  # the clips move the rig: a real check
    back = read_into(out)
    assert np.abs(back.predict(got) - models[kind].predict(want)).max() < 1e-4
    if kind == "proxy":    # the file's scale matters: the viewer .glb's rest frames (metres) are wrong here
        plain = host.layout(models[kind], ch)
        off = np.stack([hs.step(plain, b)[key] for b in bones])
        assert np.abs(off - want).max() > 0.1


@pytest.mark.parametrize("kind", ["proxy", "clustered"])
def test_read_layout_of_a_viewer_glb_is_the_host_layout(tmp_path, kind):
    """One layout, two places: read_layout of a viewer / export .glb (meshes[0].extras) gives
    the step host.layout gives, on the viewer character's bone matrices."""
    from aomitsuba.export import animation as an
    from aomitsuba.export import gltf
    from aomitsuba.motion import retarget
    ch, m = vw.character(), vw.motion()
    model = vw.model(kind)
    (tmp_path / "c.glb").write_bytes(gltf.glb_bytes(model, ch, "f32", host_motion=m))
    lay, want = read_layout(tmp_path / "c.glb"), host.layout(model, ch, m)
    rot, root, moved = retarget.pose(ch, m)
    bones = host.bone_matrices(ch, an.character_animation(ch, rot, root, m.fps, local_translations=moved))[::7]
    key = "skin_inputs" if kind == "proxy" else "features"
    got = np.stack([hs.step(lay, b)[key] for b in bones])
    ref = np.stack([hs.step(want, b)[key] for b in bones])
    assert np.abs(got - ref).max() < 1e-5 and np.ptp(ref, axis=0).max() > 0.3


PAGE = """<!doctype html><link rel="icon" href="data:,"><script type="importmap">
{"imports": {"three": "./three/build/three.module.js", "three/addons/": "./three/examples/jsm/"}}
</script><script type="module">
import * as THREE from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
import { AOModel } from './aomitsuba-ao.js';
const renderer = new THREE.WebGLRenderer();
const gltf = await new GLTFLoader().loadAsync('user_ao.glb');
const scene = new THREE.Scene();
scene.add(gltf.scene);
const ao = await AOModel.fromGLTF(gltf);
const W = 256, camera = new THREE.Camera();
// each carrying mesh drawn as points, one per vertex, its AO into pixel v of its own float target
const views = ao.meshes.map((mesh) => {
  const V = mesh.geometry.attributes.position.count, H = Math.ceil(V / W);
  const mat = ao.patch(new THREE.MeshBasicMaterial({ color: 0xffffff }), { display: 'value' }, mesh);
  const patched = mat.onBeforeCompile;
  mat.onBeforeCompile = (shader) => {
    patched(shader);
    shader.vertexShader = shader.vertexShader.replace(/}\\s*$/, `  gl_Position = vec4((float(gl_VertexID % ${W}) + 0.5)
      / ${W}.0 * 2.0 - 1.0, (float(gl_VertexID / ${W}) + 0.5) / ${H}.0 * 2.0 - 1.0, 0.0, 1.0);\\n  gl_PointSize = 1.0;\\n}`);
    shader.fragmentShader = shader.fragmentShader.replace(/}\\s*$/, '  gl_FragColor = vec4(vAO, 0.0, 0.0, 1.0);\\n}');
  };
  mat.customProgramCacheKey = () => `aomitsuba-into-test-${H}`;
  mat.blending = THREE.NoBlending;
  mat.depthTest = false;
  const points = new THREE.SkinnedMesh(mesh.geometry, mat);
  points.isMesh = false;
  points.isPoints = true;
  points.frustumCulled = false;
  points.bind(mesh.skeleton, mesh.bindMatrix);
  mesh.parent.add(points);
  mesh.visible = false;
  return { points, V, H, target: new THREE.WebGLRenderTarget(W, H, { type: THREE.FloatType }) };
});
const mixer = new THREE.AnimationMixer(gltf.scene);
const actions = gltf.animations.map((c) => mixer.clipAction(c));
window.live = {
  clips: gltf.animations.map((c) => c.name),
  meshes: ao.meshes.map((m) => m.geometry.attributes.position.count),
  pose({ a, ta, b = null, tb = 0, fade = 0 }) {
    mixer.stopAllAction();
    actions[a].reset().play();
    if (b !== null) {
      actions[b].reset().play();
      actions[a].crossFadeTo(actions[b], fade, false);
      actions[b].time = tb;
    }
    actions[a].time = ta;
    mixer.update(fade / 2);                              // half the fade: 50 % each
    ao.update();
    const out = [];
    for (const v of views) {
      for (const w of views) w.points.visible = w === v;
      renderer.setRenderTarget(v.target);
      renderer.render(scene, camera);
      const px = new Float32Array(W * v.H * 4);
      renderer.readRenderTargetPixels(v.target, 0, 0, W, v.H, px);
      out.push(Array.from({ length: v.V }, (_, i) => px[4 * i]));
    }
    renderer.setRenderTarget(null);
    return { ao: out, bones: ao.bones.map((x) => Array.from(x.matrixWorld.elements)),
             weights: actions.map((x) => x.getEffectiveWeight()), times: actions.map((x) => x.time),
             features: ao.step.x ? Array.from(ao.step.x) : null };
  },
};
</script>"""


def _page_folder(out: Path) -> None:
    """The runtime (aomitsuba-ao.js, aomitsuba-step.js, aomitsuba-shaders.js, three.js) beside the
    page, as a user's site has it."""
    from aomitsuba.export.chunks import runtime_files
    from aomitsuba.export.threejs import ensure_threejs
    from aomitsuba.export.viewer import THREE_FILES
    for name, data in runtime_files().items():
        (out / name).write_bytes(data)
    three = ensure_threejs() / "node_modules" / "three"
    for rel in THREE_FILES:
        (out / "three" / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(three / rel, out / "three" / rel)
    (out / "live.html").write_text(PAGE)


@pytest.mark.parametrize("kind,encoding", [("proxy", "f32"), ("clustered", "f32"), ("proxy", "u8")])
def test_a_users_file_plays_live_with_its_own_clips(user, tmp_path, browser, kind, encoding):
    src, ch, m, models = user
    out = tmp_path / "site"
    out.mkdir()
    save_into(models[kind], str(src), out / "user_ao.glb", encoding)
    _page_folder(out)
    model = read_into(out / "user_ao.glb")
    lay = read_layout(out / "user_ao.glb")
    doc = g.GLTF2().load_binary(str(out / "user_ao.glb"))
    into = doc.extras["aomitsuba"]["into"]
    view = doc.bufferViews[into["vertex_map"]["bufferView"]]
    vmap = np.frombuffer(doc.binary_blob()[view.byteOffset:view.byteOffset + view.byteLength], "<u4")
    assert into["primitives"] == [[0, 0], [0, 1]] and len(vmap) > ch.n_vertices   # the seam, duplicated
    with vw.serve(out) as url:
        browser.open(f"{url}/live.html")
        browser.wait_for("window.live", timeout=60)
        clips = browser.evaluate("window.live.clips")
        assert clips == ["bow", "wave"]
        assert sum(browser.evaluate("window.live.meshes")) == len(vmap)
        bow, wave = clips.index("bow"), clips.index("wave")
        fade = browser.evaluate(f"window.live.pose({{a: {bow}, ta: 0.31, b: {wave}, tb: 0.44, fade: 0.25}})")
        between = browser.evaluate(f"window.live.pose({{a: {wave}, ta: {2.5 / FPS}}})")
        rest = browser.evaluate(f"window.live.pose({{a: {bow}, ta: 0}})")
    assert fade["weights"] == [pytest.approx(0.5), pytest.approx(0.5)]
    assert fade["times"][bow] == pytest.approx(0.435) and fade["times"][wave] == pytest.approx(0.565)

    def predict(r):
        step = hs.step(lay, np.asarray(r["bones"], np.float64).reshape(-1, 4, 4).transpose(0, 2, 1))
        x = step["skin_inputs"] if kind == "proxy" else step["features"]
        return model.predict(x[None])[0][vmap], step       # per source vertex, primitive after primitive

    got = {}
    for name, r in (("fade", fade), ("between", between), ("rest", rest)):
        want, step = predict(r)
        page = np.concatenate(r["ao"])
        err = np.abs(page - want).max()
        got[name] = (page, want)
        print(f"{kind} {encoding} {name}: max |page - python| = {err:.2e} over {len(page)} vertices")
        assert err <= BOUND, (name, err)
        if r["features"] is not None:
            assert np.abs(np.asarray(r["features"]) - step["features"]).max() < 1e-5
    # a stale pose's AO fails the bound: the check can fail
    assert np.abs(got["fade"][0] - got["between"][1]).max() > 3 * BOUND
    assert np.abs(got["fade"][0] - got["rest"][1]).max() > 3 * BOUND
