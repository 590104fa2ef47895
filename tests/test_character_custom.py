"""A user's character from a TOML file in the MakeHuman formats."""

import json

import numpy as np
import pytest

from aomitsuba.character import load_character
from aomitsuba.errors import AomitsubaError


def _write_character(tmp_path):
    # A two-triangle strip skinned to a two-bone chain; OBJ in MakeHuman units (dm, Y up).
    (tmp_path / "c.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 10 0\nv 1 10 0\ng body\nf 1 2 4 3\n")
    rig = {"Hips": {"parent": "", "roll": 0.0, "head": {"default_position": [0, 0, 0]},
                    "tail": {"default_position": [0, 0, 0.5]}},
           "Spine": {"parent": "Hips", "roll": 0.0, "head": {"default_position": [0, 0, 0.5]},
                     "tail": {"default_position": [0, 0, 1.0]}}}
    (tmp_path / "rig.json").write_text(json.dumps(rig))
    weights = {"weights": {"Hips": [[0, 1.0], [1, 1.0]], "Spine": [[2, 1.0], [3, 1.0]]}}
    (tmp_path / "w.json").write_text(json.dumps(weights))
    (tmp_path / "me.toml").write_text('obj = "c.obj"\nrig = "rig.json"\nweights = "w.json"\n')
    return tmp_path / "me.toml"


def test_custom_character_loads_in_metres_z_up(tmp_path):
    ch = load_character(str(_write_character(tmp_path)))
    assert ch.n_vertices == 4 and ch.faces.shape == (2, 3)
    assert ch.skeleton.names == ("Hips", "Spine")
    np.testing.assert_allclose(ch.vertices[2], [0.0, 0.0, 1.0])  # 10 dm up (Y) -> 1 m up (Z)
    np.testing.assert_allclose(ch.weights.sum(1), 1.0)
    np.testing.assert_allclose(ch.tpose, np.tile(np.eye(3), (2, 1, 1)))


@pytest.mark.parametrize("toml, problem", [
    ('obj = "c.obj"\n', r"me\.toml: character file lacks rig, weights"),
    ('obj = "nope.obj"\nrig = "rig.json"\nweights = "w.json"\n', "nope.obj: no such file"),
    ('obj = "c.obj"\nrig = [\n', r"me\.toml:\d*:? ?invalid TOML"),
    ('obj = 5\nrig = "rig.json"\nweights = "w.json"\n', r"me\.toml: obj must be a string"),  # issue 15
])
def test_custom_character_errors_name_the_file(tmp_path, toml, problem):
    path = _write_character(tmp_path)
    path.write_text(toml)
    with pytest.raises(AomitsubaError, match=problem):
        load_character(str(path))


def test_a_zero_length_bone_is_a_one_line_error(tmp_path):
    """Issue 15, item 8: a bone with head = tail has no rest frame (it made a NaN mesh)."""
    path = _write_character(tmp_path)
    path.write_text('obj = "c.obj"\nrig = "rig.json"\nweights = "w.json"\n')
    rig = json.loads((tmp_path / "rig.json").read_text())
    rig["Spine"]["tail"]["default_position"] = rig["Spine"]["head"]["default_position"]
    (tmp_path / "rig.json").write_text(json.dumps(rig))
    with pytest.raises(AomitsubaError, match=r"rig\.json: bone 'Spine' has zero length"):
        load_character(str(path))
