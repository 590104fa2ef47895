"""Quick-look pictures of a posed character (shaded grey skin), for people checking a motion.

Shading is a per-vertex Lambert term from a light near the camera, drawn by
:class:`aomitsuba.validate.raster.Rasterizer` (pyrender backend; 8 bits are plenty here).
"""

from __future__ import annotations

import numpy as np

from ..camera import Camera

VIEW_DIRECTION = (0.55, -1.0, 0.25)  # from the target towards the eye: front-left, a bit above
BACKGROUND = 0.35


def framing_camera(vertices: np.ndarray, width: int = 384, height: int = 512,
                   fov_deg: float = 30.0) -> Camera:
    """A camera that frames ``vertices`` [V,3] from :data:`VIEW_DIRECTION` with a margin."""
    lo, hi = vertices.min(0), vertices.max(0)
    centre = 0.5 * (lo + hi)
    radius = 0.5 * float(np.linalg.norm(hi - lo))
    d = np.asarray(VIEW_DIRECTION, float)
    d /= np.linalg.norm(d)
    fov = np.radians(fov_deg) * min(1.0, width / height)
    dist = 0.9 * radius / np.sin(fov / 2)
    return Camera("preview", tuple(centre + dist * d), tuple(centre), fov_deg=fov_deg,
                  width=width, height=height)


def shade(normals: np.ndarray, camera: Camera) -> np.ndarray:
    """[V,3] linear grey per vertex: ambient plus Lambert from a light above the camera."""
    light = np.asarray(camera.eye, float) - np.asarray(camera.target, float)
    light = light / np.linalg.norm(light) + np.array([0.0, 0.0, 0.5])
    light /= np.linalg.norm(light)
    g = 0.08 + 0.8 * np.clip(np.asarray(normals, np.float64) @ light, 0.0, None)
    return np.repeat(g[:, None], 3, 1).astype(np.float32)


def render_preview(rasterizer, vertices: np.ndarray, normals: np.ndarray, faces: np.ndarray,
                   camera: Camera | None = None) -> np.ndarray:
    """[H,W,3] linear image of one posed mesh on a grey background.

    Args:
        rasterizer: an open :class:`aomitsuba.validate.raster.Rasterizer`.
        vertices, normals: [V,3]; faces: [T,3].
        camera: default :func:`framing_camera` of the vertices.
    """
    camera = camera or framing_camera(vertices)
    img = rasterizer.render(vertices, faces, camera, colors=shade(normals, camera))
    return np.where(img.mask[..., None], img.rgb, BACKGROUND).astype(np.float32)
