"""Validation: rasterize per-vertex AO, compare with ground truth and Mitsuba references.

- :mod:`.srgb`: the one linear -> sRGB step and PNG writing used for every saved image.
- :mod:`.raster`: :class:`~.raster.Rasterizer` (float32 moderngl path; 8-bit pyrender path).
"""
