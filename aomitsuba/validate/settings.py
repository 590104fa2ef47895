"""The knobs of a validation run (:class:`Settings`; the CLI exposes each)."""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import AomitsubaError


@dataclass
class Settings:
    """Knobs of a validation run (the CLI exposes each)."""

    test_fraction: float = 0.25
    image_frames: int = 3        # validation frames for image comparisons (from the reference frames)
    image_spp: int = 256         # Mitsuba per-pixel reference samples
    image_scale: float = 1.0     # scale of the scene cameras' resolution
    ref_spp: int = 4096          # reference per-vertex bake of test frames
    ref_frames: int = 24
    bake_spps: tuple = (16, 64, 256, 1024)   # GT bake points on the speed-accuracy chart
    noise_spps: tuple = (64, 256, 1024)      # noisy-GT robustness: training data spp
    noise_frames: int = 240                  # training frames re-baked per noise level
    grid_clusters: tuple = (2, 5, 10, 15)
    grid_dims: tuple = (2, 5, 10, 15)
    tiny_multiples: tuple = (1, 2, 4, 8)
    seed: int = 0
    timing_repeats: int = 3
    browser: bool = True
    cameras: tuple = ()                      # scene camera names for the image comparisons (all if empty)
    hold_out: tuple = ()                     # label globs of the test frames (default: holdout_split)

    def check(self) -> None:
        """Raise an :class:`AomitsubaError` naming the first bad knob (before any work)."""
        if not 0 < self.test_fraction < 1:
            raise AomitsubaError(f"--test-fraction must be in (0, 1), got {self.test_fraction}")
        for name in ("image_frames", "ref_frames", "noise_frames", "image_spp", "ref_spp", "timing_repeats"):
            if getattr(self, name) < 1:
                raise AomitsubaError(f"--{name.replace('_', '-')} must be >= 1, got {getattr(self, name)}")
        if self.image_frames > self.ref_frames:
            raise AomitsubaError(f"--image-frames {self.image_frames} exceeds --ref-frames {self.ref_frames}")
        if not self.image_scale > 0:
            raise AomitsubaError(f"--image-scale must be > 0, got {self.image_scale}")
        for name in ("bake_spps", "noise_spps", "grid_clusters", "grid_dims", "tiny_multiples"):
            vals = getattr(self, name)
            if not vals or any(int(v) != v or v < (0 if name == "grid_dims" else 1) for v in vals):
                raise AomitsubaError(f"--{name.replace('_', '-')}: positive integers expected, got {vals}")
        if max(self.bake_spps) >= self.ref_spp or max(self.noise_spps) >= self.ref_spp:
            raise AomitsubaError(f"--ref-spp {self.ref_spp} must exceed every --bake-spps/--noise-spps")
        if isinstance(self.hold_out, str) or any(not isinstance(p, str) or not p.strip() for p in self.hold_out):
            raise AomitsubaError(f"--hold-out: non-empty label patterns expected, got {self.hold_out!r}")
