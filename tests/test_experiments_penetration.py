"""The interpenetration attribution: which part an inside point has entered."""

import numpy as np

from aomitsuba.character.inside import entered_part
from experiments.penetration import markdown


def test_entered_part_is_the_nearest_other_part():
    rng = np.random.default_rng(0)
    # three parts as point clouds around x = 0, 1, 2
    verts = np.concatenate([rng.normal([c, 0, 0], 0.1, (50, 3)) for c in (0.0, 1.0, 2.0)])
    regions = np.repeat([0, 1, 2], 50)
    pts = np.array([[0.95, 0, 0], [1.9, 0, 0], [0.1, 0, 0]])
    # a point of part 1 near x = 0.1 has entered part 0; part 0's points near 1 and 2: parts 1, 2
    np.testing.assert_array_equal(entered_part(verts, regions, pts[:2], part=0), [1, 2])
    np.testing.assert_array_equal(entered_part(verts, regions, pts[2:], part=1), [0])


def test_markdown_lists_parts_and_clips():
    r = {"dataset": "d.zarr", "frames": 2, "vertices": 10, "inside_per_frame": 3.0, "inside_rest_pose": 1,
         "arms_in_body_per_frame": 1.5,
         "per_part": {"left hand": {"inside_per_frame": 1.5, "inside_rest_pose": 0, "inside_of": {"left thigh": 1.5}}},
         "per_clip": {"walk:s3#0": {"frames": 2, "inside_per_frame": 3.0, "arms_in_body_per_frame": 1.5}}}
    md = markdown(r, "cmd")
    assert "| left hand | 1.5 | 0 | left thigh 1.5 |" in md and "| walk:s3#0 | 2 | 3.0 | 1.5 |" in md
