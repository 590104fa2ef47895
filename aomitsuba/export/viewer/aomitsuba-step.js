// aomitsuba per-frame step for three.js: the AO shader's inputs from the skeleton's live pose.
// The same step as aomitsuba/export/host_step.py (the reference to port; its docstring has the
// layout), here on three.js objects: imported by aomitsuba-ao.js (AOModel.update) and, with it,
// bundled into the viewer. One class per model family, each with update(bones) (the model's bones,
// in its order: a viewer .glb's skin joints, a user's file's joint_nodes):
//   ProxyStep: each proxy sphere's centre = its bone's turn from rest (bone.matrixWorld times the
//     inverse of its rest world matrix, host layout inverse_bind) times its rest centre (glTF
//     scene frame), in the skinned mesh's frame (bindMatrixInverse) -> uniform aoSpheres [S]
//     (xyz, radius^2 in that frame's units). The bend input needs nothing here: the shader reads
//     the bone matrices three.js uploads for skinning.
//   ClusteredStep (clustered, regional and the baselines): the pose features from the bones'
//     world rotations in the glTF scene's frame (H_b = U_b E_b; blocks: rotations relative to
//     the parent, the root's tilt, head offsets, the root's height, constants), then per region
//     the standardized pose's distances to the K clusters, the m nearest, their MLS weights and
//     the clipped PCA coordinates -> uniforms aoCluster, aoWeight, aoY (aomitsuba.model.blending).
// Also what the layout needs read once at load: readArrays (the extras' arrays from the glTF's
// buffer views), meshFrames (a skinned mesh's rest frames) and vertexNormals (the welded skin's
// normals, for a user's --into file).
import * as THREE from 'three';

const ROTATION = 0, ROOT_TILT = 1, OFFSET = 2, HEIGHT = 3, CONSTANT = 4;

export class ProxyStep {
  /** arrays: sphere_bone [S], sphere_center [S,3] (rest, the glTF scene's frame), sphere_radius
   *  [S]; restInverse [J] Matrix4: the inverse of each model bone's world matrix at rest in the
   *  scene's frame (host inverse_bind); root: the glTF scene (the frame those are in). update(bones)
   *  takes the model's bones in its order (a user's file: mapped from its skin's joints). */
  constructor(mesh, arrays, uniforms, restInverse, root) {
    this.mesh = mesh;
    this.root = root;
    this.out = uniforms.aoSpheres.value;
    this.bone = Int32Array.from(arrays.sphere_bone.data);
    const S = this.bone.length;
    this.rest = new Float64Array(4 * S);       // restInverse * centre: constant
    this.radius = Float64Array.from(arrays.sphere_radius.data);
    const v = new THREE.Vector3();
    for (let s = 0; s < S; s++) {
      const c = arrays.sphere_center.data;
      v.set(c[3 * s], c[3 * s + 1], c[3 * s + 2]).applyMatrix4(restInverse[this.bone[s]]);
      this.rest.set([v.x, v.y, v.z], 4 * s);
    }
    this.m = new THREE.Matrix4();
  }

  update(bones) {
    const S = this.bone.length, out = this.out, rest = this.rest;
    const m = this.m.elements;
    // the mesh frame's unit in scene units (similarity transforms): radii scale by its inverse
    const w = this.mesh.matrixWorld.elements, r = this.root.matrixWorld.elements;
    const unit = Math.hypot(w[0], w[1], w[2]) / Math.hypot(r[0], r[1], r[2]);
    let last = -1;
    for (let s = 0; s < S; s++) {
      const b = this.bone[s];
      if (b !== last) { this.m.multiplyMatrices(this.mesh.bindMatrixInverse, bones[b].matrixWorld); last = b; }
      const x = rest[4 * s], y = rest[4 * s + 1], z = rest[4 * s + 2];
      out[4 * s] = m[0] * x + m[4] * y + m[8] * z + m[12];
      out[4 * s + 1] = m[1] * x + m[5] * y + m[9] * z + m[13];
      out[4 * s + 2] = m[2] * x + m[6] * y + m[10] * z + m[14];
      const q = this.radius[s] / unit;
      out[4 * s + 3] = q * q;
    }
  }
}

function typedArray(buffer, dtype, shape) {
  const n = shape.reduce((a, b) => a * b, 1);
  const Ctor = { float64: Float64Array, float32: Float32Array, int32: Int32Array, uint8: Uint8Array, uint16: Uint16Array,
                 uint32: Uint32Array,
                 float16: Uint16Array }[dtype];
  if (!Ctor) throw new Error(`aomitsuba: unsupported array dtype ${dtype}`);
  return new Ctor(buffer.slice(0), 0, n);
}

/** The arrays a block of the .glb's extras describes ({name: {bufferView, dtype, shape}}),
 *  all or those in names: {name: {data, shape}}. */
export async function readArrays(parser, described, names) {
  const out = {};
  for (const [name, d] of Object.entries(described || {})) {
    if (names && !names.includes(name)) continue;
    const buf = await parser.getDependency('bufferView', d.bufferView);
    out[name] = { data: typedArray(buf, d.dtype, d.shape), shape: d.shape };
  }
  return out;
}

/** [3V] a mesh's per-vertex normals for the proxy shader: the welded skin's normals [W,3]
 *  (the scene's rest frame) of each vertex's welded vertex vmap[offset + v], turned into the
 *  file's vertex frame, n_v = K^T n (bind K of meshFrames: vertex -> scene rest). */
export function vertexNormals(normals, vmap, offset, V, bind) {
  const out = new Float32Array(3 * V), e = bind.elements;
  for (let v = 0; v < V; v++) {
    const i = 3 * vmap[offset + v], x = normals[i], y = normals[i + 1], z = normals[i + 2];
    for (let r = 0; r < 3; r++) out[3 * v + r] = e[3 * r] * x + e[3 * r + 1] * y + e[3 * r + 2] * z;
  }
  return out;
}

const C_Y_UP = new THREE.Matrix3().set(1, 0, 0, 0, 0, 1, 0, -1, 0);   // v_y = C v_z (the rig's Z up -> Y up)

/** A skinned mesh's frames at rest, for the proxy shader: bind K (3x3: the file's vertex
 *  coordinates -> the scene's rest frame, through skeleton bone skinBone whose rest world
 *  inverse is restInverse; 0.01 I for centimetres under a 0.01 armature) and frame F with
 *  bend_rig = F^T R_p^T R_b F for R_j the linear part of bindMatrixInverse * boneMatrix_j *
 *  bindMatrix (the skinning in the mesh frame): F = G^-1 Rm^T C, G that skinning at rest, Rm
 *  the mesh's turn in the scene, C the rig's Z up -> Y up (a viewer .glb: G = Rm = I, F = C). */
export function meshFrames(scene, mesh, skinBone, restInverse) {
  const meshInScene = new THREE.Matrix4().copy(scene.matrixWorld).invert().multiply(mesh.matrixWorld);
  const k = new THREE.Matrix4().copy(restInverse).invert().multiply(mesh.skeleton.boneInverses[skinBone])
    .multiply(mesh.bindMatrix);
  const G = new THREE.Matrix3().setFromMatrix4(new THREE.Matrix4().copy(meshInScene).invert().multiply(k));
  const Rm = new THREE.Matrix3().setFromMatrix4(new THREE.Matrix4().extractRotation(meshInScene));
  return { bind: new THREE.Matrix3().setFromMatrix4(k), frame: G.invert().multiply(Rm.transpose()).multiply(C_Y_UP) };
}

// R_z(-yaw) g for a row-major 3x3 g (host_step.without_heading)
function withoutHeading(g, out) {
  const w2 = Math.max(0, 1 + g[0] + g[4] + g[8]) / 4, z2 = Math.max(0, 1 - g[0] - g[4] + g[8]) / 4;
  const wz = (g[3] - g[1]) / 4;
  let w, z;
  if (w2 >= z2) { w = Math.sqrt(w2); z = wz / Math.sqrt(Math.max(w2, 1e-300)); }
  else { z = Math.sqrt(z2); w = wz / Math.sqrt(Math.max(z2, 1e-300)); }
  const yaw = 2 * Math.atan2(z, w), c = Math.cos(yaw), s = Math.sin(yaw);
  for (let k = 0; k < 3; k++) {
    const a = g[k], b = g[3 + k];
    out[k] = c * a + s * b;
    out[3 + k] = -s * a + c * b;
    out[6 + k] = g[6 + k];
  }
  return out;
}

export class ClusteredStep {
  /** host: frames [J,3,3], blocks [B,5], block_vec [B,3], block_scale [B], constant [P];
   *  model: the cluster arrays [R,...] of meshes[0].extras.aomitsuba (feature_mean_, ...). */
  constructor(root, host, model, info, uniforms) {
    this.root = root;                                   // the glTF scene: the features' frame
    const s = info.sizes;
    Object.assign(this, { R: s.R, K: s.K, D: s.D, P: s.P, M: Math.min(info.n_blend, s.K) });
    this.frames = Float64Array.from(host.frames.data);
    this.blocks = Int32Array.from(host.blocks.data);
    this.vec = Float64Array.from(host.block_vec.data);
    this.scale = Float64Array.from(host.block_scale.data);
    this.constant = Float64Array.from(host.constant.data);
    const f64 = (n) => Float64Array.from(model[n].data);
    this.mean = f64('feature_mean_'); this.fscale = f64('feature_scale_'); this.centers = f64('centers_');
    this.cscale = f64('cluster_scale_'); this.comps = f64('pca_components_');
    this.ylo = f64('y_lo_'); this.yhi = f64('y_hi_');
    const pm = f64('pca_mean_'), { R, K, D, P } = this;
    this.yoff = new Float64Array(R * K * D);            // comps @ pca_mean: y = comps @ z - yoff
    for (let i = 0; i < R * K * D; i++) {
      let a = 0;
      const c = i * P, q = Math.floor(i / D) * P;
      for (let p = 0; p < P; p++) a += this.comps[c + p] * pm[q + p];
      this.yoff[i] = a;
    }
    const J = this.frames.length / 9;
    this.used = [...new Set(Array.from({ length: this.blocks.length / 5 }, (_, i) => [this.blocks[5 * i + 1],
      this.blocks[5 * i + 2]]).flat().filter((b) => b >= 0))];
    this.H = new Float64Array(9 * J);
    this.pos = new Float64Array(3 * J);
    this.x = new Float64Array(P);
    this.z = new Float64Array(P);
    this.d = new Float64Array(K);
    this.g = new Float64Array(9);
    this.t = new Float64Array(9);
    this.order = new Int32Array(K);
    this.phi = new Float64Array(K);
    this.inv = new THREE.Matrix4();
    this.w = new THREE.Matrix4();
    this.u = { cluster: uniforms.aoCluster.value, weight: uniforms.aoWeight.value, y: uniforms.aoY.value };
  }

  /** The pose features [P] of the bones' current pose (host_step.pose_features); bones: the
   *  model's, in its order. */
  features(bones) {
    const { H, pos, frames, x } = this;
    this.inv.copy(this.root.matrixWorld).invert();
    for (const b of this.used) {
      const e = this.w.multiplyMatrices(this.inv, bones[b].matrixWorld).elements;
      const s = Math.hypot(e[0], e[1], e[2]);
      for (let r = 0; r < 3; r++) {
        for (let c = 0; c < 3; c++) {   // H = (U / s) E, U[r][c] = e[4c + r]
          H[9 * b + 3 * r + c] = (e[r] * frames[9 * b + c] + e[4 + r] * frames[9 * b + 3 + c]
                                  + e[8 + r] * frames[9 * b + 6 + c]) / s;
        }
        pos[3 * b + r] = e[12 + r];
      }
    }
    x.set(this.constant);
    const { blocks, vec, scale, g, t } = this;
    for (let i = 0; i < blocks.length / 5; i++) {
      const kind = blocks[5 * i], b = 9 * blocks[5 * i + 1], a = 9 * blocks[5 * i + 2], col = blocks[5 * i + 3];
      if (kind === ROTATION || kind === ROOT_TILT) {
        for (let r = 0; r < 3; r++) {
          for (let c = 0; c < 2; c++) {     // only columns 0, 1 are features
            g[3 * r + c] = a < 0 || kind === ROOT_TILT   // to_rig: (x, y, z) -> (x, -z, y)
              ? (r === 0 ? H[b + c] : r === 1 ? -H[b + 6 + c] : H[b + 3 + c])
              : H[a + r] * H[b + c] + H[a + 3 + r] * H[b + 3 + c] + H[a + 6 + r] * H[b + 6 + c];
          }
        }
        let m = g;
        if (kind === ROOT_TILT) {
          for (let r = 0; r < 3; r++) g[3 * r + 2] = r === 0 ? H[b + 2] : r === 1 ? -H[b + 8] : H[b + 5];
          m = withoutHeading(g, t);
        }
        x[col] = m[0]; x[col + 1] = m[3]; x[col + 2] = m[6]; x[col + 3] = m[1]; x[col + 4] = m[4]; x[col + 5] = m[7];
      } else if (kind === OFFSET) {
        const pb = b / 3, pa = a / 3;
        for (let r = 0; r < 3; r++) {
          let v = 0;
          for (let k = 0; k < 3; k++) v += H[a + 3 * k + r] * (pos[pb + k] - pos[pa + k]);
          x[col + r] = (v - vec[3 * i + r]) * scale[i];
        }
      } else if (kind === HEIGHT) {
        x[col] = (pos[b / 3 + 1] - vec[3 * i]) * scale[i];
      }
    }
    return x;
  }

  update(bones) {
    const x = this.features(bones);
    const { R, K, D, P, M, z, d, order } = this;
    for (let r = 0; r < R; r++) {
      for (let p = 0; p < P; p++) z[p] = (x[p] - this.mean[r * P + p]) / this.fscale[r * P + p];
      for (let k = 0; k < K; k++) {
        let s = 0;
        const c = (r * K + k) * P;
        for (let p = 0; p < P; p++) { const e = z[p] - this.centers[c + p]; s += e * e; }
        d[k] = Math.sqrt(s) / this.cscale[r * K + k];
      }
      const n = Math.min(M + 1, K);                   // the n nearest, ties to the lower index
      for (let i = 0; i < n; i++) {
        let best = -1;
        for (let k = 0; k < K; k++) {
          let taken = false;
          for (let j = 0; j < i; j++) if (order[j] === k) taken = true;
          if (!taken && (best < 0 || d[k] < d[best])) best = k;
        }
        order[i] = best;
      }
      const d0 = d[order[0]];
      const b = Math.max(Math.min((K > M ? d[order[M]] : Infinity) - d0, 1), 1e-12);
      let sum = 0;
      const phi = this.phi;
      for (let i = 0; i < M; i++) { const q = (d[order[i]] - d0) / b; phi[i] = q < 1 ? (1 - q * q) ** 2 : 0; sum += phi[i]; }
      for (let i = 0; i < M; i++) {
        const k = order[i], slot = r * M + i;
        this.u.cluster[slot] = k;
        this.u.weight[slot] = phi[i] / sum;
        for (let j = 0; j < D; j++) {
          const row = ((r * K + k) * D + j);
          let y = -this.yoff[row];
          for (let p = 0; p < P; p++) y += this.comps[row * P + p] * z[p];
          this.u.y[slot * D + j] = Math.min(Math.max(y, this.ylo[row]), this.yhi[row]);
        }
      }
    }
  }
}
