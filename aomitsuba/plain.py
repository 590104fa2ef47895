"""Small shared helpers for what the stages record: JSON-able values and software versions."""

from __future__ import annotations

import math
import platform

import numpy as np
import zarr

from . import __version__


def json_safe(o):
    """numpy -> Python (arrays to lists, scalars to numbers), non-finite floats -> None, keys to
    str: what strict JSON (``allow_nan=False``) takes."""
    if isinstance(o, dict):
        return {str(k): json_safe(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [json_safe(v) for v in o]
    if isinstance(o, np.ndarray):
        return json_safe(o.tolist())
    if isinstance(o, np.generic):
        return json_safe(o.item())
    if isinstance(o, float) and not math.isfinite(o):
        return None
    return o


def versions() -> dict[str, str]:
    """The versions that a dataset or a report records (aomitsuba, Mitsuba, Dr.Jit, numpy, zarr,
    Python, machine)."""
    import drjit
    import mitsuba
    return {"aomitsuba": __version__, "mitsuba": mitsuba.__version__, "drjit": drjit.__version__,
            "numpy": np.__version__, "zarr": zarr.__version__, "python": platform.python_version(),
            "machine": platform.machine()}
