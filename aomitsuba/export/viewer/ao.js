// aomitsuba AO for three.js: the ambient occlusion of an aomitsuba .glb, from the live pose.
//
//   import { AOModel } from './aomitsuba-ao.js';        // (imports ./aomitsuba-step.js, ./aomitsuba-shaders.js)
//   const gltf = await new GLTFLoader().loadAsync('character.glb');
//   const ao = await AOModel.fromGLTF(gltf);          // the skinned mesh, coefficients, host layout
//   ao.patch(ao.mesh.material);                        // AO darkens the material's ambient (indirect) light
//   ... each frame: mixer.update(dt); ao.update(); renderer.render(scene, camera);
//
// The .glb (aomitsuba view / aomitsuba.export.gltf) holds the skin, the per-vertex coefficients
// (_AO_COEF* attributes) and the model (meshes[0].extras.aomitsuba); nothing per frame. A user's
// own file written by `aomitsuba export MODEL --format gltf --into user.glb --out user_ao.glb`
// holds the same under the document's extras.aomitsuba, the coefficients on every primitive of
// its skin: the same call reads it, ao.meshes are the carrying meshes (one per primitive) and
// ao.patchAll(options) patches each one's material; the model's bones (into.joint_nodes) are
// mapped to each skin's joints, and the file's units, armature scale and node frames are read
// at load (build the AOModel before posing; mesh nodes must not move relative to the scene,
// bones may). update()
// reads the skeleton's current bone matrices, whatever posed them (AnimationMixer clips and
// cross-fades, times between keys, IK, your own code), and sets the shader's uniforms
// (aomitsuba-step.js, the port of aomitsuba/export/host_step.py):
//   clustered / regional models: aoCluster, aoWeight [R*m], aoY [R*m*D] (the blend weights and
//     reduced pose coordinates of aomitsuba.model.blend_weights of the pose features), sent as
//     vec4 uniforms; per vertex AO = clamp(sum_i w_i (c[k_i,0] + c[k_i,1:] . y_i), 0, 1) over
//     the m slots of the vertex's region (_AO_REGION).
//   the proxy-sphere model: aoSpheres [S] (posed centre in the mesh frame, radius^2); per vertex
//     the grouped analytic occlusion of the spheres at the *skinned* position and normal, its
//     penetration sums h and the bend B = R_p^T R_b - I of its dominant bone b (p =
//     bone_parent[b]; R from three.js's own bone matrices, turned back to the rig's Z-up frame),
//     AO = clamp(c0 + c1..7 . g + c8 (g0+..+g5)^2 + c9..11 . h + c12..20 . B, 0, 1)
//     (aomitsuba.model.spheres).
// The formulas are the GLSL chunks of aomitsuba-shaders.js (generated from aomitsuba/export/shaders/,
// the same text as in `aomitsuba export --format glsl`'s shaders); this file defines their inputs.
// WebGL2 guarantees 16 vertex attributes, so the coefficients go into a data texture fetched
// by vertex index (gl_VertexID); the _AO_COEF* attributes are dropped from the geometry.
// Encodings: float32, float16 (half bits) and unorm8 (c = round(n*255) * scale + offset).
import * as THREE from 'three';
import { ClusteredStep, ProxyStep, meshFrames, readArrays, vertexNormals } from './aomitsuba-step.js';
import { CLUSTERED_AO, PROXY_AO } from './aomitsuba-shaders.js';

const WIDTH = 2048;                          // data texture width (WebGL2 guarantees 2048)
const ENC = { float32: 0, float16: 1, unorm8: 2 };

function dataTexture(data, type, texels) {
  const height = Math.max(1, Math.ceil(texels / WIDTH));
  if (height > WIDTH) throw new Error(`aomitsuba: ${texels} texels do not fit a ${WIDTH}x${WIDTH} texture`);
  const Ctor = data.constructor;
  const full = new Ctor(WIDTH * height * 4);
  full.set(data);
  const t = new THREE.DataTexture(full, WIDTH, height, THREE.RGBAFormat, type);
  t.minFilter = t.magFilter = THREE.NearestFilter;
  t.generateMipmaps = false;
  t.needsUpdate = true;
  return t;
}

const type = (enc) => [THREE.FloatType, THREE.HalfFloatType, THREE.UnsignedByteType][enc];

const vec4Count = (n) => Math.max(1, Math.ceil(n / 4));

const GLSL_COMMON = /* glsl */`
uniform highp sampler2D aoCoef;   // per vertex N texels of coefficients, texel v*N+i
uniform highp sampler2D aoTable;  // floats: u8 scale/offset pairs; proxy: group table first
varying float vAO;
#ifdef AO_GT
attribute float aoGT;
varying float vAOGT;
#endif
vec4 aoTexel(highp sampler2D t, int i) { return texelFetch(t, ivec2(i % ${WIDTH}, i / ${WIDTH}), 0); }
float aoTableAt(int i) { return aoTexel(aoTable, i / 4)[i % 4]; }
// coefficient n (0-based within the vertex) of vertex v; p = its u8 parameter row
float aoCoefAt(int v, int n, int p) {
  float c = aoTexel(aoCoef, v * AO_N + n / 4)[n % 4];
#if AO_ENC == 2
  vec4 so = aoTexel(aoTable, AO_TABLE0 / 4 + p / 2);   // (scale, offset) of rows 2q, 2q+1
  c = (p % 2 == 0) ? floor(c * 255.0 + 0.5) * so.x + so.y : floor(c * 255.0 + 0.5) * so.z + so.w;
#endif
  return c;
}
`;

// the clustered formula's inputs (the host functions of CLUSTERED_AO, aomitsuba/export/shaders/clustered_ao.glsl)
const GLSL_CLUSTERED = /* glsl */`
uniform vec4 aoCluster[AO_NC];
uniform vec4 aoWeight[AO_NC];
uniform vec4 aoY[AO_NY];
#ifdef AO_REGIONS
attribute float _ao_region;
#endif
int ao_blend_cluster(int i) { return int(aoCluster[i / 4][i % 4] + 0.5); }
float ao_blend_weight(int i) { return aoWeight[i / 4][i % 4]; }
float ao_blend_y(int i) { return aoY[i / 4][i % 4]; }
// coefficient j of cluster k of vertex v (region r: the u8 parameter row of its column)
float ao_cluster_coefficient(int v, int r, int k, int j) {
  return aoCoefAt(v, k * (AO_D + 1) + j, (r * AO_K + k) * (AO_D + 1) + j);
}
${CLUSTERED_AO}
float aoValue(int v, vec3 p, vec3 n) {
#ifdef AO_REGIONS
  return ao_blend(v, int(_ao_region + 0.5));
#else
  return ao_blend(v, 0);
#endif
}
`;

// the proxy formula's inputs (the host functions of PROXY_AO, aomitsuba/export/shaders/proxy_ao.glsl)
const GLSL_PROXY = /* glsl */`
uniform vec4 aoSpheres[AO_S];     // posed centre (mesh frame), radius^2
attribute float aoBone;           // the vertex's dominant bone
#ifdef AO_NORMAL
attribute vec3 aoNormal;          // the normal the model was fitted with (--into files)
#endif
uniform mat3 aoFrame;              // F: the mesh frame's skinning -> the rig's Z-up frame
// the linear part of model bone j's skinning matrix in the mesh frame (as skinning_vertex
// applies it); the table maps the model's bone to the mesh skeleton's
mat3 aoBoneRotation(int j) {
  return mat3(bindMatrixInverse * getBoneMatrix(aoTableAt(AO_SKIN0 + j)) * bindMatrix);
}
int aoList(int bone) { return AO_LIST0 + bone * (AO_L + 1); }   // the bone's sphere list: count, indices
int ao_list_length(int bone) { return int(aoTableAt(aoList(bone)) + 0.5); }
int ao_list_sphere(int bone, int i) { return int(aoTableAt(aoList(bone) + 1 + i) + 0.5); }
int ao_sphere_group(int bone, int s) { return int(aoTableAt(bone * AO_S + s) + 0.5); }
vec4 ao_sphere(int s) { return aoSpheres[s]; }
int ao_parent_bone(int bone) { return int(aoTableAt(AO_PARENT0 + bone) + 0.5); }
// R_p^T R_b in the rig frame: F^T R_p^T R_b F (a viewer .glb: F = C, v_y = C v_z)
mat3 ao_bend_rotation(int par, int bone) {
  return transpose(aoFrame) * transpose(aoBoneRotation(par)) * aoBoneRotation(bone) * aoFrame;
}
float ao_coefficient(int v, int i, int bone) { return aoCoefAt(v, i, bone * AO_NCOEF + i); }  // u8 rows per bone
${PROXY_AO}
float aoValue(int v, vec3 p, vec3 n) { return ao_proxy(v, int(aoBone + 0.5), p, n); }
`;

// error heat map: 0 black -> blue -> red -> yellow at |model - ground truth| = aoErrorScale
const GLSL_HEAT = /* glsl */`
uniform float aoErrorScale;
vec3 aoHeat(float e) {
  float t = clamp(e / aoErrorScale, 0.0, 1.0);
  return clamp(vec3(3.0 * t - 1.0, 3.0 * t - 2.0, 1.0 - abs(3.0 * t - 1.0)), 0.0, 1.0);
}
`;

export class AOModel {
  /** Read the AO model of an aomitsuba .glb loaded by GLTFLoader (the promise resolves once
   *  its data textures are built): a viewer / export .glb (the model under meshes[0].extras)
   *  or a user's own file written by `aomitsuba export --into` (under the document's extras;
   *  every primitive that carries _AO_COEF* gets the AO, its bones mapped from into.joint_nodes
   *  to its skin's joints). Build it before posing: it reads the scene's frames at rest. */
  static async fromGLTF(gltf) {
    const parser = gltf.parser, json = parser.json;
    const doc = json.extras?.aomitsuba;
    const info = doc || json.meshes?.[0]?.extras?.aomitsuba;
    if (!info) {
      throw new Error('aomitsuba: this glTF has no aomitsuba model (neither extras.aomitsuba of an --into file '
                      + 'nor meshes[0].extras.aomitsuba of an aomitsuba export)');
    }
    const into = doc ? info.into : null;
    if (doc && !into) throw new Error('aomitsuba: extras.aomitsuba has no "into" block (not written by --into)');
    const prims = into ? into.primitives : [[0, 0]];
    const counts = prims.map(([m, k]) => json.accessors[json.meshes[m].primitives[k].attributes.POSITION].count);
    const offsets = counts.map((_, i) => counts.slice(0, i).reduce((a, b) => a + b, 0));
    const parts = [];
    gltf.scene.traverse((o) => {
      const a = o.isSkinnedMesh && parser.associations.get(o);
      const i = a ? prims.findIndex(([m, k]) => m === a.meshes && k === (a.primitives ?? 0)) : -1;
      if (i >= 0) parts.push({ mesh: o, offset: offsets[i] });
    });
    if (!parts.length) throw new Error('aomitsuba: no skinned mesh of this glTF carries the AO coefficients');
    let jointNodes = into?.joint_nodes;
    if (!jointNodes) {       // a viewer .glb: the model's bones are its one skin's joints
      const node = json.nodes.find((n) => n.mesh === 0 && n.skin !== undefined);
      if (!node) throw new Error('aomitsuba: no skinned node uses mesh 0');
      jointNodes = json.skins[node.skin].joints;
    }
    const bones = await Promise.all(jointNodes.map((n) => parser.getDependency('node', n)));
    const arrays = await readArrays(parser, info.arrays);
    const host = info.host ? await readArrays(parser, info.host.arrays) : null;
    const vmap = into ? (await readArrays(parser, { m: into.vertex_map })).m.data : null;
    return new AOModel(gltf, parts, info, arrays, host, bones, vmap);
  }

  constructor(gltf, parts, info, arrays, host, bones, vmap = null) {
    this.gltf = gltf;
    this.info = info;
    this.kind = info.kind === 'proxy' ? 'proxy' : 'clustered';
    this.clips = gltf.animations;
    this.fps = gltf.parser.json.animations?.[0]?.extras?.aomitsuba?.fps || 30;
    this.bones = bones;                  // the model's bones (Object3D), in its order
    let top = gltf.scene;
    while (top.parent) top = top.parent;
    top.updateMatrixWorld();
    const enc = ENC[info.coefficients.encoding];
    if (enc === undefined) throw new Error(`aomitsuba: unknown encoding ${info.coefficients.encoding}`);
    const names = info.coefficients.attributes.map((n) => n.toLowerCase());
    const N = names.length;
    const defines = { AO_N: N, AO_ENC: enc };
    // aoTable: proxy group table [J,S] first, then per bone its sphere list (count, then AO_L
    // sphere indices: the spheres its table row lists, zero-padded), its bone_parent and its
    // index in the mesh's skeleton, then u8 scale/offset pairs per parameter row
    const table = [];
    const J = bones.length;
    if (this.kind === 'proxy') {
      const grp = arrays.sphere_group;
      for (let i = 0; i < grp.data.length; i++) table.push(grp.data[i]);
      const S = info.sizes.S;
      if (grp.data.length !== J * S) throw new Error(`aomitsuba: the sphere table is not [${J},${S}] (bones of the skin)`);
      const lists = [];
      for (let j = 0; j < J; j++) {
        const row = [];
        for (let s = 0; s < S; s++) if (grp.data[j * S + s] < 7) row.push(s);
        lists.push(row);
      }
      const L = Math.max(1, ...lists.map((r) => r.length));
      defines.AO_LIST0 = table.length;
      defines.AO_L = L;
      for (const row of lists) {
        table.push(row.length, ...row);
        for (let i = row.length; i < L; i++) table.push(0);
      }
      defines.AO_PARENT0 = table.length;            // then each bone's bone_parent
      if (!arrays.bone_parent) throw new Error('aomitsuba: the proxy extras lack bone_parent (export the model again)');
      for (let j = 0; j < J; j++) table.push(arrays.bone_parent.data[j]);
      defines.AO_SKIN0 = table.length;              // then each bone's skeleton index (per mesh)
      for (let j = 0; j < J; j++) table.push(0);
      defines.AO_S = S;
      defines.AO_NCOEF = info.sizes.C;              // coefficients per vertex (u8 rows per bone)
      if (arrays.normals && vmap) defines.AO_NORMAL = 1;
    } else {
      const s = info.sizes;
      Object.assign(defines, { AO_K: s.K, AO_D: s.D, AO_M: info.n_blend });
      defines.AO_NC = vec4Count(s.R * info.n_blend);
      defines.AO_NY = vec4Count(s.R * info.n_blend * s.D);
      if (s.R > 1) defines.AO_REGIONS = 1;
    }
    while (table.length % 4) table.push(0);     // u8 pairs start on a texel: one fetch per pair
    defines.AO_TABLE0 = table.length;
    if (enc === 2) {
      const sc = arrays.scale.data, off = arrays.offset.data;
      for (let i = 0; i < sc.length; i++) table.push(sc[i], off[i]);
    }
    this.defines = defines;
    const shared = this.kind === 'proxy' ? {} : {      // one pose, one blend: the same for every mesh
      aoCluster: { value: new Float32Array(4 * defines.AO_NC) },
      aoWeight: { value: new Float32Array(4 * defines.AO_NC) },
      aoY: { value: new Float32Array(4 * defines.AO_NY) },
    };
    // the inverse of each bone's rest world matrix (scene frame): the host layout's, or (files
    // before it was written) the skin's inverse bind matrices of a viewer .glb
    const restInverse = bones.map((b, j) => host?.inverse_bind
      ? new THREE.Matrix4().fromArray(host.inverse_bind.data, 16 * j).transpose()
      : parts[0].mesh.skeleton.boneInverses[j].clone().multiply(parts[0].mesh.bindMatrix));
    this.parts = parts.map(({ mesh, offset }) => {
      mesh.frustumCulled = false;    // the bounding sphere is the rest pose's, the skin moves
      const skin = bones.map((b) => mesh.skeleton.bones.indexOf(b));
      const geom = mesh.geometry;
      const V = geom.attributes.position.count;
      const Ctor = [Float32Array, Uint16Array, Uint8Array][enc];
      const packed = new Ctor(V * N * 4);
      names.forEach((name, i) => {
        const a = geom.getAttribute(name);
        if (!a || a.itemSize !== 4) throw new Error(`aomitsuba: attribute ${name} missing or not VEC4`);
        for (let v = 0; v < V; v++) for (let c = 0; c < 4; c++) packed[(v * N + i) * 4 + c] = a.array[v * 4 + c];
        geom.deleteAttribute(name);   // in the texture now: keep vertex attributes under 16
      });
      const own = table.slice();
      const part = { mesh, skin, uniforms: { ...shared } };
      if (this.kind === 'proxy') {
        const bone = arrays.vertex_bone.data;
        const vb = new Float32Array(V);
        for (let v = 0; v < V; v++) vb[v] = bone[vmap ? vmap[offset + v] : v];
        for (let v = 0; v < V; v++) {
          if (skin[vb[v]] < 0) throw new Error(`aomitsuba: bone ${vb[v]} of the model is not in the skin of ${mesh.name}`);
        }
        geom.setAttribute('aoBone', new THREE.BufferAttribute(vb, 1));
        for (let j = 0; j < J; j++) own[defines.AO_SKIN0 + j] = Math.max(skin[j], 0);
        part.uniforms.aoSpheres = { value: new Float32Array(4 * info.sizes.S) };
        let r = host?.root ? host.root.data[0] : 0;              // a bone of this skin
        if (skin[r] < 0) r = skin.findIndex((i) => i >= 0);
        const { frame, bind } = meshFrames(gltf.scene, mesh, skin[r], restInverse[r]);
        part.uniforms.aoFrame = { value: frame };
        if (arrays.normals && vmap) {    // --into: the welded skin's normals (the file's may be split or hard)
          geom.setAttribute('aoNormal', new THREE.BufferAttribute(vertexNormals(arrays.normals.data, vmap, offset, V, bind), 3));
        }
        part.step = new ProxyStep(mesh, arrays, part.uniforms, restInverse, gltf.scene);
      }
      part.uniforms.aoCoef = { value: dataTexture(packed, type(enc), V * N) };
      part.uniforms.aoTable = { value: dataTexture(Float32Array.from(own.length ? own : [0]), THREE.FloatType,
                                                   vec4Count(own.length)) };
      part.uniforms.aoErrorScale = { value: 0.2 };
      return part;
    });
    this.mesh = parts[0].mesh;                    // the first carrying mesh (a viewer .glb: the one)
    this.meshes = parts.map((p) => p.mesh);
    this.uniforms = this.parts[0].uniforms;
    if (this.kind === 'proxy') this.step = this.parts[0].step;
    else if (host) this.step = new ClusteredStep(gltf.scene, host, arrays, info, shared);
    else this.step = null;   // a model whose features are no pose of this rig (info.host absent)
    if (this.step) this.update();
    this.frame = 0;          // update() calls since
  }

  /** Set the AO uniforms from the current pose. Call it after posing (mixer.update, IK, ...)
   *  and before rendering; it refreshes the world matrices of the object tree the meshes are
   *  in first, as renderer.render does. skeleton (optional): a skeleton to read instead of each
   *  mesh's own (bones in the skin's joint order). */
  update(skeleton = null) {
    if (!this.step) throw new Error('aomitsuba: this .glb has no host layout (extras.aomitsuba.host): '
                                    + "the model's features are not a pose of this rig");
    let top = this.mesh;
    while (top.parent) top = top.parent;
    top.updateMatrixWorld();
    const bonesOf = (part) => (skeleton ? part.skin.map((i) => skeleton.bones[i]) : this.bones);
    if (this.kind === 'proxy') for (const part of this.parts) part.step.update(bonesOf(part));
    else this.step.update(bonesOf(this.parts[0]));
    this.frame++;
  }

  /** Patch every mesh that carries the AO: each gets a patched clone of its material (or
   *  make(mesh)'s material), options as patch(); returns the materials. */
  patchAll(options = {}, make = null) {
    return this.parts.map(({ mesh }) => {
      mesh.material = this.patch(make ? make(mesh) : mesh.material.clone(), options, mesh);
      return mesh.material;
    });
  }

  /** Patch a three.js material (MeshStandardMaterial, MeshLambertMaterial, MeshBasicMaterial, ...)
   *  so the AO is evaluated per vertex on the skinned mesh. options.display: 'shade' (default:
   *  AO multiplies the indirect diffuse light), 'value' (the AO as a grey level, unlit: use a
   *  white MeshBasicMaterial), 'error' (heat map of |AO - ground truth|); options.source:
   *  'model' (default) or 'gt' (a per-vertex float attribute aoGT the caller updates). mesh: the
   *  carrying mesh the material draws (default the first, this.mesh; see patchAll). */
  patch(material, options = {}, mesh = this.mesh) {
    const part = this.parts.find((p) => p.mesh === mesh);
    if (!part) throw new Error('aomitsuba: patch(material, options, mesh): that mesh carries no AO of this model');
    const display = options.display || 'shade';
    const source = options.source || 'model';
    const gt = source === 'gt' || display === 'error';
    const defines = { ...this.defines };
    if (gt) defines.AO_GT = 1;
    const head = Object.entries(defines).map(([k, v]) => `#define ${k} ${v}`).join('\n');
    const body = GLSL_COMMON + (this.kind === 'proxy' ? GLSL_PROXY : GLSL_CLUSTERED);
    const eval_ = /* glsl */`
#ifdef AO_NORMAL
      vAO = aoValue(gl_VertexID, transformed, normalize((skinMatrix * vec4(aoNormal, 0.0)).xyz));
#else
      vAO = aoValue(gl_VertexID, transformed, normalize(objectNormal));
#endif
#ifdef AO_GT
      vAOGT = aoGT;
#endif
`;
    const frag = display === 'error' ? 'vec3(aoHeat(abs(vAO - vAOGT)))' : (source === 'gt' ? 'vAOGT' : 'vAO');
    material.onBeforeCompile = (shader) => {
      Object.assign(shader.uniforms, part.uniforms);
      shader.vertexShader = shader.vertexShader
        .replace('#include <skinning_pars_vertex>', `#include <skinning_pars_vertex>\n${head}\n${body}`)
        .replace('#include <skinning_vertex>', `#include <skinning_vertex>\n${eval_}`);
      let f = shader.fragmentShader.replace('#include <common>', `#include <common>\nvarying float vAO;\n` +
        (gt ? 'varying float vAOGT;\n' : '') + (display === 'error' ? GLSL_HEAT : ''));
      if (display === 'shade') {
        f = f.replace('#include <aomap_fragment>', `#include <aomap_fragment>\n` +
          `reflectedLight.indirectDiffuse *= ${frag};\nreflectedLight.indirectSpecular *= ${frag};`);
      } else {
        f = f.replace('vec4 diffuseColor = vec4( diffuse, opacity );',
                      `vec4 diffuseColor = vec4( diffuse * ${frag}, opacity );`);
      }
      shader.fragmentShader = f;
    };
    material.customProgramCacheKey = () => `aomitsuba-${this.kind}-${display}-${source}-${head}`;
    material.needsUpdate = true;
    return material;
  }
}
