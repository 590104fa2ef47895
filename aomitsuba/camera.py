"""Pinhole cameras shared by the Mitsuba reference renderer and the pyrender raster path."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Camera:
    """A look-at pinhole camera (metres, Z up world).

    Attributes:
        name: e.g. "front", "armpit".
        eye, target: [3] world positions; the camera looks from ``eye`` towards ``target``.
        up: [3] approximate up direction.
        fov_deg: vertical field of view in degrees.
        width, height: image size in pixels.
    """

    name: str
    eye: tuple[float, float, float]
    target: tuple[float, float, float]
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)
    fov_deg: float = 35.0
    width: int = 256
    height: int = 256

    def world_from_camera(self) -> np.ndarray:
        """[4,4] OpenGL-style camera-to-world: the camera looks down its -Z, +Y is image up."""
        eye, target = np.asarray(self.eye, float), np.asarray(self.target, float)
        back = eye - target
        back /= np.linalg.norm(back)
        right = np.cross(np.asarray(self.up, float), back)
        right /= np.linalg.norm(right)
        up = np.cross(back, right)
        m = np.eye(4)
        m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = right, up, back, eye
        return m
