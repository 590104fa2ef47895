"""Headless rasterization of a mesh carrying a per-vertex attribute (AO, colours), unlit.

One interface, :class:`Rasterizer`, with two backends that draw the same thing: each vertex's
attribute, interpolated across triangles (perspective-correct), no lights, no shading, no tone
mapping; the result is *linear* (PNGs go through :func:`aomitsuba.validate.srgb.to_srgb`).

- ``backend="float"`` (default, used by every metric): OpenGL 3.3 through moderngl on an EGL
  context, into an RGBA32F framebuffer, one sample at each pixel centre. The attribute and the
  view depth come back as float32, so image-space errors are not limited by 8-bit storage.
- ``backend="pyrender"``: pyrender's OffscreenRenderer with ``RenderFlags.FLAT`` and vertex
  colours (4x MSAA). pyrender reads its colour buffer as 8 bits. Measured on MakeHuman GT AO
  (3 frames x the 6 scene cameras, silhouette pixels excluded): mean |8-bit - float| 0.0024,
  of which the rounding is 0.00093 (~1/1020) and the rest MSAA blending across depth edges
  inside the silhouette (p99 up to 0.1 in full-body views) -- as large as the 1024-spp GT noise
  (0.0024), hence the float path for metrics. Kept for previews (``aomitsuba preview``), where
  8 bits is plenty. One pyrender renderer is shared per process (see :func:`_shared_pyrender`).

Cameras: :class:`aomitsuba.camera.Camera` (OpenGL ``world_from_camera()``, vertical fov).
Image row 0 is the top of the picture, as in Mitsuba's film.
Set ``PYOPENGL_PLATFORM=egl`` before importing pyrender on a headless machine (the module does
it when unset).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np

from ..camera import Camera
from ..errors import AomitsubaError
from .srgb import to_srgb, write_png  # noqa: F401  (re-exported: one sRGB step everywhere)

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

BACKENDS = ("float", "pyrender")


@dataclass
class RasterImage:
    """One rendered view.

    Attributes:
        rgb: [H,W,3] float32 linear attribute (a scalar attribute is repeated in all three
            channels); 0 outside the mask.
        mask: [H,W] bool, pixels covered by the mesh.
        depth: [H,W] float32 view depth (metres along the camera's viewing axis); 0 outside.
    """

    rgb: np.ndarray
    mask: np.ndarray
    depth: np.ndarray

    @property
    def value(self) -> np.ndarray:
        """[H,W] float32 the scalar attribute (channel 0), NaN outside the mask."""
        return np.where(self.mask, self.rgb[..., 0], np.nan).astype(np.float32)


def projection_matrix(fov_deg: float, aspect: float, near: float, far: float) -> np.ndarray:
    """[4,4] OpenGL clip-from-camera matrix for a vertical field of view (degrees)."""
    f = 1.0 / math.tan(math.radians(fov_deg) / 2.0)
    p = np.zeros((4, 4))
    p[0, 0], p[1, 1] = f / aspect, f
    p[2, 2], p[2, 3] = (far + near) / (near - far), 2.0 * far * near / (near - far)
    p[3, 2] = -1.0
    return p


def unproject(depth: np.ndarray, camera: Camera) -> np.ndarray:
    """World positions [H,W,3] of the pixel centres of a view depth image [H,W] (metres along
    the viewing axis, as in :attr:`RasterImage.depth`), aspect from the image size."""
    h, w = depth.shape
    t = math.tan(math.radians(camera.fov_deg) / 2.0)
    x = ((np.arange(w) + 0.5) / w * 2.0 - 1.0) * t * (w / h)
    y = (1.0 - (np.arange(h) + 0.5) / h * 2.0) * t
    d = np.asarray(depth, np.float64)
    p_cam = np.stack([x[None, :] * d, y[:, None] * d, -d], axis=-1)
    m = camera.world_from_camera()
    return (p_cam @ m[:3, :3].T + m[:3, 3]).astype(np.float32)


def _depth_range(vertices: np.ndarray, camera_from_world: np.ndarray) -> tuple[float, float]:
    """Near/far planes that bracket the mesh tightly (depth-buffer precision), metres."""
    z = -(vertices @ camera_from_world[:3, :3].T + camera_from_world[:3, 3])[:, 2]
    zmax = float(z.max()) if len(z) else 1.0
    if zmax <= 0:
        return 0.01, 1.0  # everything behind the camera: an empty image
    near = max(float(z.min()) * 0.5, zmax * 1e-4)
    return near, zmax * 1.5 + 1e-3


def _attributes(n_vertices: int, values, colors) -> np.ndarray:
    if (values is None) == (colors is None):
        raise AomitsubaError("render: pass exactly one of values[V] or colors[V,3]")
    if values is not None:
        a = np.asarray(values, np.float32)
        if a.shape != (n_vertices,):
            raise AomitsubaError(f"render: values has shape {a.shape}, expected ({n_vertices},)")
        return np.repeat(a[:, None], 3, axis=1)
    a = np.asarray(colors, np.float32)
    if a.shape != (n_vertices, 3):
        raise AomitsubaError(f"render: colors has shape {a.shape}, expected ({n_vertices}, 3)")
    return a


_VERT = """
#version 330
uniform mat4 clip_from_world;
uniform mat4 camera_from_world;
in vec3 in_pos;
in vec3 in_attr;
out vec3 v_attr;
out float v_depth;
void main() {
    v_attr = in_attr;
    v_depth = -(camera_from_world * vec4(in_pos, 1.0)).z;
    gl_Position = clip_from_world * vec4(in_pos, 1.0);
}
"""
_FRAG = """
#version 330
in vec3 v_attr;
in float v_depth;
out vec4 out_color;
void main() { out_color = vec4(v_attr, v_depth); }
"""


_PYRENDER = None


def _shared_pyrender(w: int, h: int):
    """The process's one pyrender OffscreenRenderer, resized per render. pyrender's ``delete()``
    calls eglTerminate on the process-wide EGL display, which kills every other renderer's
    context, so renderers are never deleted, only shared."""
    global _PYRENDER
    if _PYRENDER is None:
        import pyrender
        _PYRENDER = pyrender.OffscreenRenderer(w, h)
    return _PYRENDER


class Rasterizer:
    """Draws meshes with a per-vertex attribute, unlit, headless.

    Args:
        width, height: output size in pixels; None takes each camera's own ``width``/``height``
            (the resolution of the Mitsuba reference renders).
        backend: "float" (moderngl, RGBA32F, exact) or "pyrender" (8-bit colour buffer).

    Use as a context manager, or call :meth:`close`, to free the GL context.
    """

    def __init__(self, width: int | None = None, height: int | None = None, backend: str = "float"):
        if backend not in BACKENDS:
            raise AomitsubaError(f"unknown raster backend {backend!r} (choose from {', '.join(BACKENDS)})")
        if (width is None) != (height is None) or (width is not None and (width < 1 or height < 1)):
            raise AomitsubaError(f"raster size {width}x{height}: give both, each >= 1, or neither")
        self.width, self.height, self.backend = width, height, backend
        self._ctx = self._prog = self._fbo = None
        self._fbo_size = None
        self._pyr = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self) -> None:
        self._pyr = None  # the shared pyrender renderer stays (see _shared_pyrender)
        if self._ctx is not None:
            self._ctx.release()
            self._ctx = self._prog = self._fbo = None

    def size(self, camera: Camera) -> tuple[int, int]:
        """(width, height) of the images rendered for ``camera``."""
        return (self.width, self.height) if self.width is not None else (int(camera.width), int(camera.height))

    def render(self, vertices: np.ndarray, faces: np.ndarray, camera: Camera,
               values: np.ndarray | None = None, colors: np.ndarray | None = None) -> RasterImage:
        """Draw one mesh.

        Args:
            vertices: [V,3] world positions (metres, Z up).
            faces: [T,3] int vertex indices.
            camera: the view; vertical fov ``camera.fov_deg``, aspect from the output size.
            values: [V] scalar attribute (e.g. AO) -- or --
            colors: [V,3] linear RGB attribute.

        Returns:
            :class:`RasterImage` of size ``self.size(camera)``.
        """
        v = np.ascontiguousarray(vertices, np.float32)
        f = np.ascontiguousarray(faces, np.int32)
        if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3:
            raise AomitsubaError(f"render: vertices {v.shape} / faces {f.shape}, expected [V,3] / [T,3]")
        if len(f) and (f.min() < 0 or f.max() >= len(v)):
            raise AomitsubaError(f"render: face indices outside [0, {len(v)})")
        attr = _attributes(len(v), values, colors)
        w, h = self.size(camera)
        world_from_camera = camera.world_from_camera()
        camera_from_world = np.linalg.inv(world_from_camera)
        near, far = _depth_range(v.astype(np.float64), camera_from_world)
        proj = projection_matrix(camera.fov_deg, w / h, near, far)
        if self.backend == "float":
            return self._render_float(v, f, attr, w, h, proj, camera_from_world)
        return self._render_pyrender(v, f, attr, w, h, camera, world_from_camera, near, far)

    # -- moderngl, float32 ---------------------------------------------------------------
    def _render_float(self, v, f, attr, w, h, proj, camera_from_world) -> RasterImage:
        import moderngl

        if self._ctx is None:
            self._ctx = moderngl.create_context(standalone=True, backend="egl")
            self._prog = self._ctx.program(vertex_shader=_VERT, fragment_shader=_FRAG)
        ctx = self._ctx
        with ctx:
            if self._fbo_size != (w, h):
                if self._fbo is not None:
                    self._fbo.release()
                self._fbo = ctx.framebuffer(color_attachments=[ctx.renderbuffer((w, h), 4, dtype="f4")],
                                            depth_attachment=ctx.depth_renderbuffer((w, h)))
                self._fbo_size = (w, h)
            self._prog["clip_from_world"].write((proj @ camera_from_world).T.astype("f4").tobytes())
            self._prog["camera_from_world"].write(camera_from_world.T.astype("f4").tobytes())
            vbo = ctx.buffer(np.concatenate([v, attr], axis=1).astype("f4").tobytes())
            ibo = ctx.buffer(f.astype("u4").tobytes())
            vao = ctx.vertex_array(self._prog, [(vbo, "3f 3f", "in_pos", "in_attr")], index_buffer=ibo,
                                   index_element_size=4)
            try:
                self._fbo.use()
                ctx.viewport = (0, 0, w, h)
                ctx.disable(moderngl.CULL_FACE | moderngl.BLEND)  # two-sided, like Mitsuba's rays
                ctx.enable(moderngl.DEPTH_TEST)
                self._fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
                vao.render(moderngl.TRIANGLES)
                ctx.finish()
                raw = np.frombuffer(self._fbo.read(components=4, dtype="f4"), np.float32)
            finally:
                vao.release(), vbo.release(), ibo.release()
        img = raw.reshape(h, w, 4)[::-1]  # GL rows go bottom-up
        depth = np.ascontiguousarray(img[..., 3])
        mask = depth > 0
        rgb = np.where(mask[..., None], img[..., :3], 0).astype(np.float32)
        return RasterImage(rgb, mask, depth)

    # -- pyrender, 8-bit ---------------------------------------------------------------------
    def _render_pyrender(self, v, f, attr, w, h, camera, world_from_camera, near, far) -> RasterImage:
        import pyrender

        if self._pyr is None:
            self._pyr = _shared_pyrender(w, h)
        self._pyr.viewport_width, self._pyr.viewport_height = w, h
        rgba = np.concatenate([attr, np.ones((len(v), 1), np.float32)], axis=1)
        material = pyrender.MetallicRoughnessMaterial(baseColorFactor=(1.0, 1.0, 1.0, 1.0), doubleSided=True)
        prim = pyrender.Primitive(positions=v, indices=f, color_0=rgba, material=material,
                                  mode=pyrender.constants.GLTF.TRIANGLES)
        scene = pyrender.Scene(bg_color=(0.0, 0.0, 0.0, 0.0), ambient_light=(0.0, 0.0, 0.0))
        scene.add(pyrender.Mesh([prim]))
        scene.add(pyrender.PerspectiveCamera(yfov=math.radians(camera.fov_deg), aspectRatio=w / h,
                                             znear=near, zfar=far), pose=world_from_camera)
        flags = (pyrender.RenderFlags.FLAT | pyrender.RenderFlags.RGBA
                 | pyrender.RenderFlags.SKIP_CULL_FACES)
        color, depth = self._pyr.render(scene, flags=flags)
        depth = np.asarray(depth, np.float32)
        mask = depth > 0
        rgb = np.where(mask[..., None], color[..., :3].astype(np.float32) / 255.0, 0).astype(np.float32)
        return RasterImage(rgb, mask, np.where(mask, depth, 0).astype(np.float32))
