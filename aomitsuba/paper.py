"""The published numbers this project compares with (no stage imports).

Kirk & Arikan 2006, "Real-time ambient occlusion for dynamic character skins", Table 1: per
(clusters, dims) of their clustered model, the mean absolute AO error and the model size in MB,
on their character, motion set and GT (so beside ours for orientation only). Used by the
validation report's Table 1 analog and by the Table 1 experiments."""

from __future__ import annotations

#: Kirk & Arikan 2006, Table 1: (clusters, dims) -> (mean abs error, model MB)
TABLE1 = {(5, 5): (0.011, 4.5), (5, 10): (0.008, 8.1), (5, 15): (0.007, 11.6),
          (10, 5): (0.008, 8.8), (10, 10): (0.006, 16.0), (10, 15): (0.005, 23.2),
          (15, 5): (0.008, 13.1), (15, 10): (0.006, 23.9), (15, 15): (0.005, 34.7)}

#: the (clusters, dims) values of that table's grid
TABLE1_GRID = (5, 10, 15)
