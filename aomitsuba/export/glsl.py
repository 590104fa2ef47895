"""A GLSL 330 core vertex shader that evaluates the blended AO model per vertex.

``ao_vertex.glsl`` is the template, the blend its chunk ``shaders/clustered_ao.glsl`` (the text
three.js's shader includes too: :mod:`.chunks`); :func:`shader_source` specializes it to one quantized
model (R regions, K, D, m, format). The renderer uploads :func:`shader_buffers` once as
texture buffers (with the vertex's region when R > 1) and, each frame, the uniforms of
:func:`frame_uniforms` (every region's ``blend_weights``: cost O(R K P D) per frame on the
CPU, then O(m D) per vertex on the GPU, from its region's m slots).
:func:`run_shader` runs it headless (moderngl, EGL) with transform feedback of ``v_ao``;
:func:`shader_agreement` compares that with the Python model.
"""

from __future__ import annotations

import os
import sys
from importlib import resources

import numpy as np

from ..errors import AomitsubaError
from ..model import state as st
from . import quantize as qz
from .chunks import assemble

_FORMAT_CODE = {"f32": 0, "f16": 1, "u8": 2}
_SCHEME_CODE = {"column": 0, "vertex_cluster": 1, "": 0}
#: GL_MAX_VERTEX_UNIFORM_COMPONENTS that OpenGL 3.3 guarantees (the shader's per-frame
#: uniforms must fit in it on any GL 3.3 driver)
MIN_VERTEX_UNIFORM_COMPONENTS = 1024


def template() -> str:
    """The unspecialized host shader (``// @DEFINES@`` marks where the constants go,
    ``// @CLUSTERED_AO@`` where :func:`shader_source` puts the formula's chunk, :mod:`.chunks`)."""
    return resources.files(__package__).joinpath("ao_vertex.glsl").read_text()


def n_active(model) -> int:
    """m: clusters blended per frame (``blend_weights`` returns this many)."""
    return min(int(getattr(model, "n_blend", 1)), np.shape(model.coef_)[0])


def uniform_components(n_regions: int, n_blend: int, n_dims: int) -> int:
    """Default-block uniform components the shader declares: R m clusters, R m weights,
    R m D coordinates and the mat4."""
    return n_regions * n_blend * (2 + n_dims) + 16


def shader_source(q: qz.QuantizedCoef, n_blend: int, n_regions: int = 1) -> str:
    """The shader for coefficients ``q`` blended over ``n_blend`` (= m) clusters per frame
    in each of ``n_regions`` (= R) regions."""
    K, _, D1 = q.shape
    if q.column_regions not in (1, n_regions):
        raise AomitsubaError(f"the 8-bit columns are per {q.column_regions} regions, the shader has {n_regions}")
    need = uniform_components(n_regions, n_blend, D1 - 1)
    if need > MIN_VERTEX_UNIFORM_COMPONENTS:
        raise AomitsubaError(f"the AO shader needs {need} vertex uniform components (R={n_regions} "
                             f"regions x m={n_blend} blended x (D+2)={D1 + 1}, + 16), more than the "
                             f"{MIN_VERTEX_UNIFORM_COMPONENTS} OpenGL 3.3 guarantees; export fewer "
                             f"regions, blended clusters or dims")
    defines = "\n".join([f"#define AO_R {n_regions}", f"#define AO_K {K}", f"#define AO_D {D1 - 1}",
                         f"#define AO_M {n_blend}",
                         f"#define AO_FORMAT {_FORMAT_CODE[q.format]}",
                         f"#define AO_U8_SCHEME {_SCHEME_CODE[q.scheme]}",
                         f"#define AO_COLUMN_R {q.column_regions}"])
    src = template()
    if "// @DEFINES@" not in src:
        raise AomitsubaError("ao_vertex.glsl: template lacks the '// @DEFINES@' marker")
    return assemble(src, "clustered", "ao_vertex.glsl").replace("// @DEFINES@", defines)


def shader_buffers(q: qz.QuantizedCoef, region: np.ndarray | None = None) -> dict[str, tuple[np.ndarray, str]]:
    """Texture buffer contents: name -> (flat array, GL internal format).

    Args:
        q: the quantized coefficients.
        region: [V] the vertex's region, for a shader with R > 1 regions (None: R = 1).
    """
    static_values, _ = qz.dequantized_parts(q)
    V = len(q.static_mask)
    slot = np.full(V, -1, np.int32)
    slot[~q.static_mask] = np.arange(int((~q.static_mask).sum()), dtype=np.int32)
    static = np.zeros(V, np.float32)
    static[q.static_mask] = static_values
    fmt = {"f32": "R32F", "f16": "R16F", "u8": "R8UI"}[q.format]
    out = {"ao_slot": (slot, "R32I"), "ao_static": (static, "R32F"),
           "ao_coef": (np.ascontiguousarray(q.data).ravel(), fmt)}
    if region is not None:
        out["ao_region"] = (np.asarray(region).astype(np.uint8), "R8UI")
    if q.format == "u8":
        pf = "R32F" if q.scheme == "column" else "R16F"
        out["ao_scale"] = (np.ascontiguousarray(q.scale).ravel(), pf)
        out["ao_offset"] = (np.ascontiguousarray(q.offset).ravel(), pf)
    if out["ao_coef"][0].size == 0:  # every vertex static: GL wants a non-empty buffer
        out["ao_coef"] = (np.zeros(1, out["ao_coef"][0].dtype), fmt)
    return out


def region_buffer(model) -> np.ndarray | None:
    """The ``region`` argument of :func:`shader_buffers` for ``model``: its [V] region
    index when it has several regions, else None."""
    return np.asarray(model.region_) if model.n_regions > 1 else None


def frame_uniforms(model, features) -> dict[str, np.ndarray]:
    """Per-frame uniforms for F poses, region-major (region r's m slots are r*m .. r*m+m-1).

    Args:
        model: a fitted ClusteredAO (R = 1) or RegionalAO.
        features: [F,P] pose features.

    Returns:
        ``ao_cluster`` [F,R*m] int32, ``ao_weight`` [F,R*m] float32, ``ao_y`` [F,R*m*D] float32.
    """
    idx, w, y = st.blend_weights(model, features)
    F = len(idx)
    return {"ao_cluster": idx.reshape(F, -1).astype(np.int32), "ao_weight": w.reshape(F, -1).astype(np.float32),
            "ao_y": y.reshape(F, -1).astype(np.float32)}


def run_shader(source: str, buffers: dict, uniforms: dict[str, np.ndarray], n_vertices: int) -> np.ndarray:
    """Run the vertex shader headless for each frame and read back ``v_ao``.

    Args:
        source: the shader (:func:`shader_source`).
        buffers: :func:`shader_buffers`.
        uniforms: :func:`frame_uniforms` (each [F,...]).
        n_vertices: V.

    Returns:
        [F,V] float32 AO as the GPU computed it.
    """
    import moderngl
    if "OpenGL" not in sys.modules:  # PyOpenGL binds its platform on first import
        os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    from OpenGL import GL
    from OpenGL import platform as gl_platform
    if "EGL" not in type(gl_platform.PLATFORM).__name__:
        raise AomitsubaError("PyOpenGL was loaded for a non-EGL platform; set PYOPENGL_PLATFORM=egl "
                             "before anything imports OpenGL")

    try:
        ctx = moderngl.create_context(standalone=True, backend="egl")
    except Exception as e:  # no EGL/GL on this machine: an environment problem, say so
        raise AomitsubaError(f"cannot create a headless OpenGL context (EGL): {e}") from None
    textures = []
    try:
        fbo = ctx.simple_framebuffer((1, 1))  # a complete framebuffer: drawing needs one
        fbo.use()
        try:
            prog = ctx.program(vertex_shader=source, varyings=["v_ao"])
        except moderngl.Error as e:
            raise AomitsubaError(f"GLSL compile/link failed: {e}") from None
        keep = []
        for unit, (name, (data, fmt)) in enumerate(buffers.items()):
            buf = ctx.buffer(np.ascontiguousarray(data).tobytes())
            keep.append(buf)
            tex = int(GL.glGenTextures(1))
            textures.append(tex)
            GL.glActiveTexture(GL.GL_TEXTURE0 + unit)
            GL.glBindTexture(GL.GL_TEXTURE_BUFFER, tex)
            GL.glTexBuffer(GL.GL_TEXTURE_BUFFER, getattr(GL, f"GL_{fmt}"), buf.glo)
            loc = GL.glGetUniformLocation(prog.glo, name)
            if loc >= 0:  # moderngl does not know buffer samplers: set the unit through GL
                GL.glProgramUniform1i(prog.glo, loc, unit)
        if "ao_mvp" in prog:
            prog["ao_mvp"].write(np.eye(4, dtype=np.float32).tobytes())
        out = ctx.buffer(reserve=4 * n_vertices)
        vao = ctx.vertex_array(prog, [])
        F = len(next(iter(uniforms.values())))
        result = np.empty((F, n_vertices), np.float32)
        for f in range(F):
            for name, arr in uniforms.items():
                if name in prog:  # whole arrays: a length mismatch is an error
                    prog[name].write(np.ascontiguousarray(arr[f]).tobytes())
            vao.transform(out, mode=moderngl.POINTS, vertices=n_vertices)
            result[f] = np.frombuffer(out.read(), np.float32)
        if ctx.error != "GL_NO_ERROR":
            raise AomitsubaError(f"OpenGL error while running the AO shader: {ctx.error}")
        return result
    finally:
        if textures:
            GL.glDeleteTextures(np.array(textures, np.uint32))
        ctx.release()


def shader_agreement(model, q: qz.QuantizedCoef, features) -> dict:
    """Run the shader for ``q`` on ``features`` [F,P] and compare with the Python model.

    Returns:
        ``max_abs_vs_python`` (against the same quantized model in Python),
        ``max_abs_vs_f32`` (against the float32 ``model``), ``bound_max`` (the largest
        quantization bound, :func:`~.quantize.ao_error_bound` with each vertex's region's
        blending), and ``excess``: the largest
        ``|gpu - f32| - bound`` (<= 1e-4 means within the bound up to float32 rounding).
    """
    V = np.shape(model.coef_)[1]
    uniforms = frame_uniforms(model, features)
    src = shader_source(q, n_active(model), model.n_regions)
    gpu = run_shader(src, shader_buffers(q, region_buffer(model)), uniforms, V)
    f32 = model.predict(features)
    py = qz.quantized_model(model, q).predict(features)
    region = np.asarray(getattr(model, "region_", np.zeros(V, np.int32)))
    bound = qz.ao_error_bound(qz.coef_error_bound(q), *st.blend_weights(model, features), region=region)
    d32 = np.abs(gpu.astype(np.float64) - f32)
    return {"frames": int(len(gpu)), "vertices": int(V),
            "max_abs_vs_python": float(np.abs(gpu.astype(np.float64) - py).max()),
            "max_abs_vs_f32": float(d32.max()), "bound_max": float(bound.max()),
            "excess": float((d32 - bound).max())}
