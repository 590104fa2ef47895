"""Re-posing a dataset's frames from its stored arrays: each motion keeps its rest directions
(the limb correction of a mocap whose zero pose is not the T-pose) and its leg length."""

import numpy as np
import pytest
from motion_cmu import cmu_bvh

from aomitsuba.bake.bake import bake
from aomitsuba.bake.dataset import Dataset
from aomitsuba.character import load_character
from aomitsuba.motion import Motion
from aomitsuba.motion.bvh import Bvh
from aomitsuba.motion.retarget import skin
from aomitsuba.motion.synth import synthesize
from aomitsuba.motion.transfer import bvh_to_motion

FRAMES = 6


@pytest.fixture(scope="module")
def character():
    return load_character("procedural")


@pytest.fixture(scope="module")
def cmu_motion():
    """A CMU-style clip (zero pose: legs ~20 deg apart) with random joint angles and root motion."""
    b = cmu_bvh()
    rng = np.random.default_rng(3)
    frames = rng.uniform(-40, 40, (FRAMES, b.n_channels))
    frames[:, :3] = rng.uniform(-5, 5, (FRAMES, 3)) + [0, 17, 0]  # CMU units, standing height
    m = bvh_to_motion(Bvh(b.names, b.parents, b.offsets, b.channels, frames, b.frame_time,
                          b.end_sites, b.path))
    assert m.rest_directions is not None and np.isnan(m.rest_directions).any()
    assert m.leg_length != pytest.approx(0.85)  # file units: what a rebuild must not default
    return m


@pytest.fixture(scope="module")
def dataset(tmp_path_factory, character, cmu_motion):
    out = tmp_path_factory.mktemp("repose") / "ds.zarr"
    bake(character, [cmu_motion, synthesize(frames=20, seed=2).subset(slice(0, 4))], out, spp=4,
         replicates=2, chunk_frames=4)
    return out


def _without(m: Motion, **changes) -> Motion:
    fields = dict(joints=m.joints, rotations=m.rotations, root_translation=m.root_translation, fps=m.fps,
                  labels=m.labels, sequence=m.sequence, frame_index=m.frame_index, source=m.source,
                  leg_length=m.leg_length, rest_directions=m.rest_directions)
    return Motion(**{**fields, **changes})


def test_rebuilt_motions_pose_the_frames_as_baked(dataset, character, cmu_motion):
    ds = Dataset.open(dataset)
    parts = ds.motions()
    assert [p.n_frames for p in parts] == [FRAMES, 4]
    assert sum(p.n_frames for p in parts) == len(ds.ao)
    bvh_part, synth_part = parts
    np.testing.assert_array_equal(bvh_part.rest_directions, cmu_motion.rest_directions)  # NaN rows too
    assert bvh_part.leg_length == pytest.approx(cmu_motion.leg_length, rel=1e-12)
    assert bvh_part.fps == cmu_motion.fps and synth_part.rest_directions is None
    want = skin(character, cmu_motion)[0]
    np.testing.assert_allclose(skin(character, bvh_part)[0], want, atol=1e-6)
    # what a rebuild without the stored keys gave: limbs off by the zero-pose difference,
    # root moved by the wrong leg length
    no_rest = skin(character, _without(bvh_part, rest_directions=None))[0]
    no_leg = skin(character, _without(bvh_part, leg_length=0.85))[0]
    assert np.abs(no_rest - want).max() > 0.02 and np.abs(no_leg - want).max() > 0.02


def test_validation_inputs_pose_each_motion_with_its_own(dataset, character, cmu_motion):
    from aomitsuba.bake.scene import load_scene
    from aomitsuba.model import StaticAO
    from aomitsuba.validate.inputs import Inputs, motion_at, scene_cameras

    ds = Dataset.open(dataset)
    parts = ds.motions()
    inp = Inputs(model=StaticAO().fit(ds.features, ds.ao), model_path="static", dataset=str(dataset),
                 features=ds.features, ao=ds.ao, std_error=ds.std_error, labels=ds.labels,
                 sequence=ds.sequence, frame_index=ds.frame_index, spp=4, character=character,
                 motions=parts, cameras=scene_cameras(load_scene("procedural"), character, parts))
    rows = [FRAMES + 1, 2, FRAMES + 3, 0]  # both motions, out of order
    verts = inp.pose(rows)[0]
    np.testing.assert_allclose(verts[1], skin(character, cmu_motion, [2])[0][0], atol=1e-6)
    np.testing.assert_allclose(verts[0], skin(character, parts[1], [1])[0][0], atol=1e-6)
    assert motion_at(parts, FRAMES + 3) == (parts[1], 3)
    front = [c for c in inp.cameras(2, verts[1]) if c.name == "front"][0]
    want = load_scene("procedural").camera("front").resolve(character, cmu_motion, 2, verts[1])
    assert front == want
    with pytest.raises(Exception, match="out of range"):
        motion_at(parts, FRAMES + 4)


def test_old_dataset_rebuilds_with_defaults_and_a_rerun_records_the_keys(tmp_path, character, cmu_motion):
    out = tmp_path / "old.zarr"
    bake(character, [cmu_motion], out, spp=4, replicates=2, chunk_frames=8, frames="0:3")
    ds = Dataset.open(out, "r+")
    entries = ds.attrs["motions"]
    for e in entries:  # as written before the keys existed
        for k in ("rest_directions", "leg_length", "fps"):
            del e[k]
    ds._update_attrs({"motions": entries})
    old = Dataset.open(out).motions()[0]
    assert old.rest_directions is None and old.leg_length == 0.85
    s = bake(character, [cmu_motion], out, spp=4, replicates=2, chunk_frames=8, frames="0:3")
    assert s.frames_baked == 0  # complete: recorded, nothing re-traced
    new = Dataset.open(out).motions()[0]
    np.testing.assert_array_equal(new.rest_directions, cmu_motion.rest_directions)
    np.testing.assert_allclose(skin(character, new)[0], skin(character, cmu_motion, [0, 1, 2])[0], atol=1e-6)
