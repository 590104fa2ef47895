"""The bake against an independent implementation (numpy sampling + embreex tracing)."""

import os

import numpy as np
import pytest

from aomitsuba.bake import ao
from aomitsuba.bake.crosscheck import compare, embree_ao
from aomitsuba.character import load_character
from aomitsuba.motion.retarget import skin

pytest.importorskip("embreex")


def _check(character, motion, frames, n_points, spp, seed=0):
    eps = ao.mesh_epsilon(character.vertices)
    verts, normals = skin(character, motion, frames=frames)
    rng = np.random.default_rng(seed)
    rows = []
    for f in range(len(frames)):
        sel = rng.choice(character.n_vertices, n_points, replace=False)
        a, sa = ao.vertex_ao(verts[f], normals[f], character.faces, spp, frame_key=int(frames[f]),
                             epsilon=eps)
        b, sb = embree_ao(verts[f], character.faces, verts[f][sel], normals[f][sel], spp, eps, seed=f)
        rows.append((a[sel], sa[sel], b, sb))
    return compare(*(np.concatenate([r[k] for r in rows]) for k in range(4)))


def _assert_agree(c):
    assert abs(c["mean_difference"]) < 4 * c["mean_difference_std_error"], c
    assert c["mean_abs_difference"] < 1.1 * c["mean_abs_difference_expected"], c
    assert 0.85 < c["rms_difference"] / c["rms_difference_expected"] < 1.15, c


def test_agrees_with_independent_embree_on_synthetic_poses():
    from aomitsuba.motion.synth import synthesize
    c = load_character("procedural")
    _assert_agree(_check(c, synthesize(frames=300, seed=4), [40, 170, 260], 1500, 256))


@pytest.mark.skipif(not os.environ.get("AOMITSUBA_MOCAP_BVH"),
                    reason="set AOMITSUBA_MOCAP_BVH to a real mocap BVH (e.g. a CMU clip)")
def test_agrees_with_independent_embree_on_real_mocap():
    from aomitsuba.motion.bvh import read_bvh
    from aomitsuba.motion.transfer import bvh_to_motion
    m = bvh_to_motion(read_bvh(os.environ["AOMITSUBA_MOCAP_BVH"]))
    name = os.environ.get("AOMITSUBA_MOCAP_CHARACTER", "procedural")
    frames = np.linspace(0, m.n_frames - 1, 4).round().astype(int)
    _assert_agree(_check(load_character(name), m, frames, 2000, 256))
