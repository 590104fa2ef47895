"""The export stage: compressed model files and runtime formats.

- :mod:`.quantize`: float16 / 8-bit coefficients, static-vertex pruning, trimming to a budget,
  and the stated error bound of each format.
- :mod:`.aoz`: the versioned ``.aoz`` model file (``save_aoz``, ``load_aoz``).
- :mod:`.gltf`: a ``.glb`` with the skinned rest mesh and the AO model.
- :mod:`.glsl`: a GLSL 330 vertex shader evaluating the model, its per-frame uniforms and a
  headless moderngl run of it.
"""
