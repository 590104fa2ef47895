"""The export stage: compressed model files and runtime formats.

- :mod:`.quantize`: float16 / 8-bit coefficients, static-vertex pruning, trimming to a budget,
  and the stated error bound of each format.
- :mod:`.aoz`: the versioned ``.aoz`` model file (``save_aoz``, ``load_aoz``).
- :mod:`.gltf`: a ``.glb`` with the skinned rest mesh and the AO model.
- :mod:`.glsl`: a GLSL 330 vertex shader evaluating the model, its per-frame uniforms and a
  headless moderngl run of it.
- :mod:`.family`: how each model family goes into those formats; :mod:`.clustered` and
  :mod:`.proxy` are the families (imported here, which registers them).
"""

from pathlib import Path

from ..model.io import load_model
from . import clustered, proxy  # noqa: F401  (registers the export families, aomitsuba.export.family)
from .aoz import load_aoz


def load_model_file(path):
    """Any model file: a fitted model ``.npz`` (:func:`aomitsuba.model.io.load_model`) or an
    exported ``.aoz`` (:func:`.aoz.load_aoz`, coefficients dequantized), by suffix."""
    if Path(path).suffix == ".aoz":
        return load_aoz(path)
    return load_model(path)
