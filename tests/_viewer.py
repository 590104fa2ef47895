"""Helpers of the web viewer tests: small models on the procedural character, the browser's
AO-only frame against the project's own raster of the same frame, camera and AO values, and
the live page (:data:`LIVE_PAGE`: a viewer folder's aomitsuba-ao.js posed by three.js, its AO
read back per vertex)."""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from aomitsuba.export.cdp import serve  # noqa: F401  (the tests serve folders with it)
from aomitsuba.validate import viewer_check
from aomitsuba.validate.viewer_check import MAE_BOUND, READY, compare, shot  # noqa: F401


@lru_cache(maxsize=None)
def character():
    from aomitsuba.character import load_character
    return load_character("procedural")


@lru_cache(maxsize=None)
def motion():
    from aomitsuba.motion.synth import synthesize
    return synthesize(frames=48, seed=2)


def fake_ao(x: np.ndarray, n_vertices: int) -> np.ndarray:
    """A smooth, pose-dependent stand-in AO [F,V] (the tests need the shader's values, not a
    physical AO; the baked dataset's ground truth covers that)."""
    rng = np.random.default_rng(0)
    w = rng.normal(size=(x.shape[1], n_vertices)) * 0.3 / np.sqrt(x.shape[1])
    return np.clip(0.55 + 0.4 * np.tanh(x @ w), 0, 1).astype(np.float32)


@lru_cache(maxsize=None)
def model(kind: str):
    """A small fitted model of ``kind`` ("clustered", "nearest", "regional", "proxy") for the character."""
    from aomitsuba.motion.features import pose_features
    ch, m = character(), motion()
    meta = {"character": ch.name, "character_hash": ch.content_hash}
    if kind == "proxy":
        from aomitsuba.model import ProxyAO
        from aomitsuba.model.spheres import ProxyRig, skin_inputs
        x = skin_inputs(ch, m)
        out = ProxyAO(ProxyRig.of(ch, vertices_per_sphere=300)).fit(x, fake_ao(x, ch.n_vertices))
    else:
        from aomitsuba.model import ClusteredAO, NearestClusterAO, RegionalAO, body_regions
        x = pose_features(m)
        if kind == "nearest":                  # a baseline: one cluster blended (m = 1)
            out = NearestClusterAO(n_clusters=3)
        elif kind == "regional":
            out = RegionalAO(regions=body_regions(ch), n_clusters=3, n_dims=2,
                             n_init=1)
        else:
            out = ClusteredAO(n_clusters=3, n_dims=3, n_init=2)
        out.fit(x, fake_ao(x, ch.n_vertices))
    out.meta_ = meta
    return out


@lru_cache(maxsize=None)
def makehuman_proxy(ch):
    """A proxy-sphere model on MakeHuman (the family the demo's --auto picks; fewer spheres
    than the demo's 95 to keep the fit short), on :func:`fake_ao` of the motion."""
    from aomitsuba.model import ProxyAO
    from aomitsuba.model.spheres import ProxyRig, skin_inputs
    x = skin_inputs(ch, motion())
    out = ProxyAO(ProxyRig.of(ch, vertices_per_sphere=400)).fit(x, fake_ao(x, ch.n_vertices))
    out.meta_ = {"character": ch.name, "character_hash": ch.content_hash}
    return out


def bake_dataset(path):
    """A 6-frame bake of the motion's first frames (16 spp): ground truth for the GT views."""
    from aomitsuba.bake.bake import bake
    bake(character(), [motion()], path, spp=16, frames="0:6", chunk_frames=6)
    return path


def reference(folder, motion_path, frames, frame: int, ch=None, values=None) -> dict:
    """:func:`aomitsuba.validate.viewer_check.reference`, on the test character by default."""
    return viewer_check.reference(folder, motion_path, frames, frame, ch or character(), values)


# the test page: the folder's aomitsuba-ao.js in a bare three.js scene; pose(spec) poses the
# skeleton with the mixer, runs ao.update() and renders the AO of every vertex into pixel v of
# a float target (a SkinnedMesh drawn as points, the patched material's vAO as its colour)
LIVE_PAGE = """<!doctype html><link rel="icon" href="data:,"><script type="importmap">
{"imports": {"three": "./three/build/three.module.js", "three/addons/": "./three/examples/jsm/"}}
</script><script type="module">
import * as THREE from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
import { AOModel } from './aomitsuba-ao.js';
const renderer = new THREE.WebGLRenderer();
const gltf = await new GLTFLoader().loadAsync('character.glb');
const scene = new THREE.Scene();
scene.add(gltf.scene);
const ao = await AOModel.fromGLTF(gltf);
const mesh = ao.mesh, V = mesh.geometry.attributes.position.count, W = 256, H = Math.ceil(V / W);
const mat = ao.patch(new THREE.MeshBasicMaterial({ color: 0xffffff }), { display: 'value' });
const patched = mat.onBeforeCompile;
mat.onBeforeCompile = (shader) => {
  patched(shader);
  shader.vertexShader = shader.vertexShader.replace(/}\\s*$/, `  gl_Position = vec4((float(gl_VertexID % ${W}) + 0.5)
    / ${W}.0 * 2.0 - 1.0, (float(gl_VertexID / ${W}) + 0.5) / ${H}.0 * 2.0 - 1.0, 0.0, 1.0);\\n  gl_PointSize = 1.0;\\n}`);
  shader.fragmentShader = shader.fragmentShader.replace(/}\\s*$/, '  gl_FragColor = vec4(vAO, 0.0, 0.0, 1.0);\\n}');
};
mat.customProgramCacheKey = () => 'aomitsuba-live-test';
mat.blending = THREE.NoBlending;
mat.depthTest = false;
const points = new THREE.SkinnedMesh(mesh.geometry, mat);
points.isMesh = false;
points.isPoints = true;                      // drawn as points: one per vertex
points.frustumCulled = false;
points.bind(mesh.skeleton, mesh.bindMatrix);
mesh.parent.add(points);
mesh.visible = false;
const target = new THREE.WebGLRenderTarget(W, H, { type: THREE.FloatType });
const camera = new THREE.Camera();
const mixer = new THREE.AnimationMixer(gltf.scene);
const actions = gltf.animations.map((c) => mixer.clipAction(c));
window.live = {
  clips: gltf.animations.map((c) => c.name),
  fps: gltf.parser.json.animations[0].extras.aomitsuba.fps,
  pose({ a, ta, b = null, tb = 0, fade = 0 }) {
    mixer.stopAllAction();
    actions[a].reset().play();
    if (b !== null) {
      actions[b].reset().play();
      actions[a].crossFadeTo(actions[b], fade, false);   // 1 -> 0 and 0 -> 1 over fade seconds
      actions[b].time = tb;
    }
    actions[a].time = ta;
    mixer.update(fade / 2);                              // half the fade: 50 % each
    ao.update();
    renderer.setRenderTarget(target);
    renderer.render(scene, camera);
    const px = new Float32Array(W * H * 4);
    renderer.readRenderTargetPixels(target, 0, 0, W, H, px);
    renderer.setRenderTarget(null);
    const u = ao.uniforms;
    return { ao: Array.from({ length: V }, (_, v) => px[4 * v]),
             bones: mesh.skeleton.bones.map((x) => Array.from(x.matrixWorld.elements)),
             weights: actions.map((x) => x.getEffectiveWeight()), times: actions.map((x) => x.time),
             features: ao.step.x ? Array.from(ao.step.x) : null,
             uniforms: u.aoWeight ? { w: Array.from(u.aoWeight.value), k: Array.from(u.aoCluster.value),
                                      y: Array.from(u.aoY.value) } : null };
  },
};
</script>"""


def page_bones(r) -> np.ndarray:
    """[J,4,4] the page's bone world matrices (three.js's column-major elements)."""
    return np.asarray(r["bones"], np.float64).reshape(-1, 4, 4).transpose(0, 2, 1)
