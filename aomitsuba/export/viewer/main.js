// The aomitsuba web viewer (written by `aomitsuba view`; bundled with three.js into viewer.js).
// Data: window.AOMITSUBA_VIEW from data.js = { meta, glb (base64), gt (base64 float16 [F,V] or null) }.
// The glb's animations (one per played sequence) play live through three.js's AnimationMixer:
// clip A, optionally cross-faded with clip B (a weight slider, or a timed crossFadeTo), and the
// AO follows the skeleton's current pose every frame (AOModel.update). A "frame" is a played row:
// clip A = the row's clip at its keyframe time (shot mode, the GT and error views: the nearest
// keyframe of clip A).
// URL parameters: frame=N (start frame), view=shaded|ao|gt|error, ao=0|1 (shaded view: AO on/off),
//   paused=1, shot=1 (render the frame once at the meta camera's size, no UI, then expose
//   window.aomitsuba.pixels: base64 RGBA rows bottom-up), bench=N (time N frames AO on vs off,
//   and the per-frame step: AOModel.update against AnimationMixer.update).
// window.aomitsuba.ready / .error tell a driver (aomitsuba.export.cdp) where the page stands.
import * as THREE from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';
import { AOModel } from './ao.js';

const state = window.aomitsuba = { ready: false, error: null };
window.addEventListener('error', (e) => { state.error = String(e.message || e); });
window.addEventListener('unhandledrejection', (e) => { state.error = String(e.reason && e.reason.stack || e.reason); });

function decode(b64) {
  const s = atob(b64);
  const out = new Uint8Array(s.length);
  for (let i = 0; i < s.length; i++) out[i] = s.charCodeAt(i);
  return out;
}

function b64(bytes) {
  let s = '';
  for (let i = 0; i < bytes.length; i += 0x8000) s += String.fromCharCode.apply(null, bytes.subarray(i, i + 0x8000));
  return btoa(s);
}

const params = new URLSearchParams(location.search);
const data = window.AOMITSUBA_VIEW;
const meta = data.meta;
const shot = params.get('shot') === '1';
const bench = parseInt(params.get('bench') || '0', 10);

async function main() {
  const gltf = await new GLTFLoader().parseAsync(decode(data.glb).buffer, '');
  const ao = await AOModel.fromGLTF(gltf);
  const mesh = ao.mesh;
  const V = mesh.geometry.attributes.position.count;
  const F = meta.frames;
  let gt = null;
  if (data.gt) {
    const raw = decode(data.gt);
    gt = new Uint16Array(raw.buffer, 0, F * V);
    mesh.geometry.setAttribute('aoGT', new THREE.BufferAttribute(new Float32Array(V), 1));
  }

  const cam = meta.camera;
  const width = shot ? cam.width : window.innerWidth, height = shot ? cam.height : window.innerHeight;
  const renderer = new THREE.WebGLRenderer({ antialias: !shot && !bench, preserveDrawingBuffer: shot });
  renderer.setPixelRatio(shot || bench ? 1 : window.devicePixelRatio);
  renderer.setSize(width, height);
  renderer.outputColorSpace = THREE.SRGBColorSpace;
  document.body.appendChild(renderer.domElement);
  const gl = renderer.getContext();

  const scene = new THREE.Scene();
  scene.background = new THREE.Color(shot ? 0x000000 : 0x30343a);
  scene.add(gltf.scene);
  scene.add(new THREE.HemisphereLight(0xffffff, 0x606060, 2.6));
  const sun = new THREE.DirectionalLight(0xffffff, 0.8);
  sun.position.set(2, 4, 3);
  scene.add(sun);

  const camera = new THREE.PerspectiveCamera(cam.fov, width / height, cam.near, cam.far);
  camera.up.fromArray(cam.up);
  camera.position.fromArray(cam.eye);
  camera.lookAt(new THREE.Vector3().fromArray(cam.target));

  const mixer = new THREE.AnimationMixer(gltf.scene);
  const clips = meta.clips;                      // [{name, start, frames}] in row order, = gltf.animations
  const actions = gltf.animations.map((c) => { const x = mixer.clipAction(c); x.play(); x.setEffectiveWeight(0); return x; });
  let clipA = 0, clipB = clips.length > 1 ? 1 : 0, fadeB = 0;
  function weigh() {
    actions.forEach((x, i) => {
      x.enabled = true;                 // a finished crossFadeTo disables the action it faded out
      x.setEffectiveWeight(i === clipA ? (clipB === clipA ? 1 : 1 - fadeB) : i === clipB ? fadeB : 0);
    });
  }
  weigh();
  let fading = null;                  // a running crossFadeTo: { from, to, until } (mixer seconds)

  // one material per (display, source): 'off' is plain shading without the AO shader
  const base = mesh.material;
  const materials = {};
  function material(view, aoOn) {
    const key = view === 'shaded' ? `shaded-${aoOn ? 'ao' : 'off'}` : view;
    if (!materials[key]) {
      if (key === 'shaded-off') {
        materials[key] = new THREE.MeshStandardMaterial({ color: 0xd8c8b8, roughness: 0.85 });
      } else if (key === 'shaded-ao') {
        materials[key] = ao.patch(new THREE.MeshStandardMaterial({ color: 0xd8c8b8, roughness: 0.85 }));
      } else {
        const m = new THREE.MeshBasicMaterial({ color: 0xffffff });
        materials[key] = ao.patch(m, { display: view === 'error' ? 'error' : 'value',
                                       source: view === 'gt' ? 'gt' : 'model' });
      }
    }
    return materials[key];
  }
  if (base && base.dispose) base.dispose();

  let frame = Math.min(Math.max(parseInt(params.get('frame') || '0', 10), 0), F - 1);
  let view = params.get('view') || 'shaded';
  if ((view === 'gt' || view === 'error') && !gt) throw new Error(`view=${view} needs the ground truth (a baked dataset's motion)`);
  let aoOn = params.get('ao') !== '0';
  let playing = !shot && !bench && params.get('paused') !== '1';

  // follow: the camera moves with the root bone's horizontal travel since the first row
  let follow = params.get('follow') !== '0';
  let shift = new THREE.Vector3();
  const follow0 = new THREE.Vector3().fromArray(meta.follow0);
  const rootBone = mesh.skeleton.bones[meta.root_bone];
  function moveCamera() {
    const want = new THREE.Vector3();
    if (follow) { want.setFromMatrixPosition(rootBone.matrixWorld).sub(follow0); want.y = 0; }
    const d = want.clone().sub(shift);
    camera.position.add(d);
    if (state.controls) state.controls.target.add(d);
    shift = want;
  }

  // the row clip A shows now (its nearest keyframe), for the frame readout and the GT views
  const rowNow = () => clips[clipA].start + Math.min(clips[clipA].frames - 1,
    Math.round(actions[clipA].time * ao.fps));
  function showGT() {
    if (!gt) return;
    const row = rowNow();
    const a = mesh.geometry.attributes.aoGT;
    for (let v = 0; v < V; v++) a.array[v] = THREE.DataUtils.fromHalfFloat(gt[row * V + v]);
    a.needsUpdate = true;
  }
  function pose(dt) {                 // advance the mixer (dt seconds), then the AO from the pose
    mixer.update(dt);
    ao.update();
    frame = rowNow();
    moveCamera();
    showGT();
  }
  function setFrame(f) {              // row f: its clip as A at its keyframe (every clip in step)
    f = ((f % F) + F) % F;
    const c = clips.findIndex((x) => f >= x.start && f < x.start + x.frames);
    if (c !== clipA) {
      if (clipB === clipA) clipB = c;
      clipA = c;
      weigh();
    }
    for (const x of actions) x.time = (f - clips[c].start) / ao.fps;
    pose(0);
  }

  const pixel = new Uint8Array(4);
  const timer = gl.getExtension('EXT_disjoint_timer_query_webgl2');
  function renderSynced(queries) {   // render, then wait for the GPU (a 1-pixel read): wall ms
    const t0 = performance.now();
    const q = queries && timer ? gl.createQuery() : null;
    if (q) gl.beginQuery(timer.TIME_ELAPSED_EXT, q);
    renderer.render(scene, camera);
    if (q) { gl.endQuery(timer.TIME_ELAPSED_EXT); queries.push(q); }
    gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, pixel);
    return performance.now() - t0;
  }
  async function gpuMs(queries) {   // timer-query results (ms), null where unavailable or disjoint
    if (!queries.length) return null;
    for (let i = 0; i < 200 && !gl.getQueryParameter(queries[queries.length - 1], gl.QUERY_RESULT_AVAILABLE); i++) {
      await new Promise((r) => setTimeout(r, 5));
    }
    const out = [];
    for (const q of queries) {
      out.push(gl.getQueryParameter(q, gl.QUERY_RESULT_AVAILABLE) ? gl.getQueryParameter(q, gl.QUERY_RESULT) / 1e6 : NaN);
      gl.deleteQuery(q);
    }
    return gl.getParameter(timer.GPU_DISJOINT_EXT) || out.some(Number.isNaN) ? null : out;
  }

  // interleaved blocks (10, or fewer for small n) of frames per mode; per mode the median ms per
  // frame over all its frames (wall: render + GPU wait; gpu: EXT_disjoint_timer_query_webgl2 where
  // the browser has it) and each block's wall median (a ratio per block pair tells the spread)
  async function timeModes(n, modes) {
    const blocks = Math.min(10, n), per = Math.ceil(n / blocks);
    const times = Object.fromEntries(modes.map((m) => [m, []]));
    const queries = Object.fromEntries(modes.map((m) => [m, []]));
    const blockMed = Object.fromEntries(modes.map((m) => [m, []]));
    const med = (a) => { const s = [...a].sort((x, y) => x - y); return s[Math.floor(s.length / 2)]; };
    const mean = (a) => a.reduce((x, y) => x + y, 0) / a.length;
    for (const m of modes) { mesh.material = material(m.split(':')[0], m.endsWith(':on')); for (let i = 0; i < 3; i++) renderSynced(); }
    for (let rep = 0; rep < blocks; rep++) {
      for (const m of modes) {
        mesh.material = material(m.split(':')[0], m.endsWith(':on'));
        const t = [];
        for (let i = 0; i < per; i++) { setFrame(frame + 1); t.push(renderSynced(queries[m])); }
        times[m].push(...t);
        blockMed[m].push(med(t));
      }
    }
    const out = {};
    for (const m of modes) {
      const g = await gpuMs(queries[m]);
      out[m] = { median_ms: med(times[m]), mean_ms: mean(times[m]), frames: times[m].length,
                 block_median_ms: blockMed[m], gpu_median_ms: g ? med(g) : null };
    }
    return out;
  }

  // the per-frame step's cost: ms per AOModel.update (the AO inputs from the bones) and per
  // AnimationMixer.update (three.js posing the same skeleton), over n frames at new times,
  // each timed over a batch of calls (the browser's clock is coarse); medians over the frames
  function timeStep(n) {
    const batch = 500, med = (a) => { const s = [...a].sort((x, y) => x - y); return s[Math.floor(s.length / 2)]; };
    const up = [], mix = [];
    for (let i = 0; i < n; i++) {
      let t0 = performance.now();
      for (let j = 0; j < batch; j++) mixer.update(0.37 / ao.fps / batch);
      mix.push((performance.now() - t0) / batch);
      t0 = performance.now();
      for (let j = 0; j < batch; j++) ao.update();
      up.push((performance.now() - t0) / batch);
    }
    return { update_ms: med(up), mixer_ms: med(mix), frames: n, batch, kind: ao.kind };
  }

  setFrame(frame);
  mesh.material = material(view, aoOn);

  const dbg = gl.getExtension('WEBGL_debug_renderer_info');
  state.renderer = dbg ? gl.getParameter(dbg.UNMASKED_RENDERER_WEBGL) : gl.getParameter(gl.RENDERER);
  state.vertices = V;
  state.frames = F;
  state.kind = ao.kind;

  if (shot) {
    renderer.render(scene, camera);
    const px = new Uint8Array(width * height * 4);
    gl.readPixels(0, 0, width, height, gl.RGBA, gl.UNSIGNED_BYTE, px);
    Object.assign(state, { width, height, frame, pixels: b64(px), ready: true });
    return;
  }
  if (bench) {
    state.bench = await timeModes(bench, ['shaded:off', 'shaded:on']);
    state.bench.step = timeStep(Math.max(bench, 50));
    state.ready = true;
    return;
  }

  // interactive viewer ---------------------------------------------------------------------
  const controls = new OrbitControls(camera, renderer.domElement);
  controls.target.fromArray(cam.target).add(shift);
  state.controls = controls;
  controls.update();
  const ui = document.getElementById('ui');
  const $ = (id) => document.getElementById(id);
  ui.hidden = false;
  $('title').textContent = `${meta.title} · ${ao.kind} model · ${meta.encoding} · ${V.toLocaleString()} vertices`;
  const scrub = $('scrub');
  scrub.max = String(F - 1);
  for (const o of $('view').options) if (o.value === 'gt' || o.value === 'error') o.disabled = !gt;
  $('view').value = view;
  $('aoOn').checked = aoOn;
  $('follow').checked = follow;
  $('follow').onchange = (e) => { follow = e.target.checked; moveCamera(); };
  const apply = () => { mesh.material = material(view, aoOn); };
  $('view').onchange = (e) => { view = e.target.value; apply(); };
  $('aoOn').onchange = (e) => { aoOn = e.target.checked; apply(); };
  for (const id of ['clipA', 'clipB']) {
    clips.forEach((c, i) => $(id).add(new Option(`${c.name} (${c.frames} frames)`, String(i))));
  }
  $('clipA').value = String(clipA);
  $('clipB').value = String(clipB);
  const fade = $('fade');
  $('clipA').onchange = (e) => { clipA = parseInt(e.target.value, 10); fading = null; weigh(); pose(0); };
  $('clipB').onchange = (e) => { clipB = parseInt(e.target.value, 10); fading = null; weigh(); pose(0); };
  fade.oninput = () => { fadeB = parseFloat(fade.value); fading = null; weigh(); pose(0); };
  $('xfade').onclick = () => {        // three.js's own cross-fade, A -> B over 1 s, then B is A
    if (clipB === clipA) return;
    fadeB = 0;
    weigh();
    actions[clipA].crossFadeTo(actions[clipB], 1.0, false);
    fading = { from: clipA, to: clipB, until: mixer.time + 1.0 };
    if (!playing) $('play').click();
  };
  $('play').onclick = () => { playing = !playing; $('play').textContent = playing ? 'pause' : 'play'; };
  $('play').textContent = playing ? 'pause' : 'play';
  $('prev').onclick = () => { playing = false; $('play').textContent = 'play'; setFrame(frame - 1); };
  $('next').onclick = () => { playing = false; $('play').textContent = 'play'; setFrame(frame + 1); };
  scrub.oninput = () => { setFrame(parseInt(scrub.value, 10)); };
  $('measure').onclick = async () => {
    const keep = mesh.material, was = playing;
    playing = false;
    $('cost').textContent = 'measuring...';
    const r = await timeModes(40, ['shaded:off', 'shaded:on']);
    mesh.material = keep;
    playing = was;
    const off = r['shaded:off'].median_ms, on = r['shaded:on'].median_ms;
    const g = r['shaded:on'].gpu_median_ms !== null
      ? ` (GPU timer: ${r['shaded:on'].gpu_median_ms.toFixed(2)} vs ${r['shaded:off'].gpu_median_ms.toFixed(2)} ms)` : '';
    $('cost').textContent = `AO on ${on.toFixed(2)} ms vs off ${off.toFixed(2)} ms per frame: AO costs ` +
      `${(on - off).toFixed(2)} ms (x${(on / off).toFixed(2)})${g}`;
  };
  window.addEventListener('resize', () => {
    camera.aspect = window.innerWidth / window.innerHeight;
    camera.updateProjectionMatrix();
    renderer.setSize(window.innerWidth, window.innerHeight);
  });
  let last = performance.now(), recent = [];
  function tick(now) {
    requestAnimationFrame(tick);
    if (playing) pose(Math.min((now - last) / 1000, 0.1));
    if (fading && mixer.time >= fading.until) {   // the fade is over: B plays alone, as A
      [clipA, clipB] = [fading.to, fading.from];
      fading = null;
      fadeB = 0;
      weigh();
      $('clipA').value = String(clipA);
      $('clipB').value = String(clipB);
    }
    fade.value = String(fading ? actions[fading.to].getEffectiveWeight() : fadeB);
    last = now;
    controls.update();
    recent.push(renderSynced());
    if (recent.length > 30) recent.shift();
    const ms = recent.reduce((a, b) => a + b, 0) / recent.length;
    scrub.value = String(frame);
    const w = fading ? actions[fading.to].getEffectiveWeight() : clipB === clipA ? 0 : fadeB;
    $('frame').textContent = `frame ${frame + 1}/${F}` + (meta.labels ? ` ${meta.labels[frame]}` : '') +
      ` t=${actions[clipA].time.toFixed(2)} s` + (w > 0 ? ` + ${Math.round(100 * w)}% ${clips[fading ? fading.to : clipB].name}` : '');
    $('ms').textContent = `${ms.toFixed(2)} ms/frame (render + GPU wait, ${view}${view === 'shaded' ? (aoOn ? ', AO on' : ', AO off') : ''})`;
  }
  state.ready = true;
  requestAnimationFrame(tick);
}

main().catch((e) => { state.error = String(e && e.stack || e); console.error(e); });
