"""aomitsuba: precomputed ambient occlusion for animated character skins.

Pipeline, one subpackage per stage:
character -> motion -> bake -> model -> validate -> export.
"""

__version__ = "0.1.0"
