"""Recombined training poses (experiments.proxy_mix): the recombination, its errors, the run
and its page."""

import numpy as np
import pytest

from aomitsuba.errors import AomitsubaError
from aomitsuba.motion.cmu import label_subject
from experiments import proxy_mix as pmx


def _labelled(frames=96):
    from aomitsuba.motion.synth import synthesize
    m = synthesize(frames=frames, seed=4, classes=("walk", "crouch", "reach"))
    m.labels = np.array([f"{c}:s{1 + int(q) % 3}" for c, q in zip(m.labels, m.sequence)])
    return m


def test_upper_body_is_the_lower_back_subtree():
    assert pmx.UPPER[0] == "LowerBack" and {"Head", "LeftHand", "RThumb", "Spine1"} <= set(pmx.UPPER)
    assert not {"Hips", "LeftUpLeg", "RightFoot", "LHipJoint"} & set(pmx.UPPER)


def test_recombine_keeps_the_legs_and_takes_the_upper_body_from_the_same_subject():
    m = _labelled()
    r = pmx.recombine(m, seed=1)
    up = [m.joints.index(j) for j in pmx.UPPER if j in m.joints]
    low = [k for k in range(len(m.joints)) if k not in up]
    np.testing.assert_array_equal(r.rotations[:, low], m.rotations[:, low])
    np.testing.assert_array_equal(r.root_translation, m.root_translation)
    subj = np.array([label_subject(c) for c in m.labels])
    assert [label_subject(c) for c in r.labels] == subj.tolist() and all(c.startswith("mix:") for c in r.labels)
    moved = 0
    for i in range(m.n_frames):     # each frame's upper body is some frame of the same subject
        same = np.flatnonzero((m.rotations[:, up] == r.rotations[i, up]).all(axis=(1, 2, 3)))
        assert len(same) and (subj[same] == subj[i]).all()
        moved += i not in same
    assert moved > m.n_frames // 2
    np.testing.assert_array_equal(pmx.recombine(m, seed=1).rotations, r.rotations)


def test_recombine_refuses_frames_without_a_subject():
    m = _labelled(24)
    m.labels = np.array(["walk"] * m.n_frames)
    with pytest.raises(AomitsubaError, match="name a CMU subject"):
        pmx.recombine(m)


def test_run_scores_both_fits_and_writes_its_page(three_subjects, tmp_path):
    from aomitsuba.bake.bake import bake
    from aomitsuba.character import load_character
    mix = tmp_path / "mix.zarr"
    bake(load_character("procedural"), [pmx.recombine(_labelled().subset(slice(0, 96, 2)))], mix, spp=4, replicates=2)
    res = pmx.run(three_subjects[0], mix, log=lambda s: None)
    assert set(res["rows"]) == set(pmx.CANDIDATES) and res["chosen"] in pmx.CANDIDATES
    assert res["mix"]["frames"] == 48
    for r in res["rows"].values():
        assert 0 < r["inner"] < 0.5 and set(r["per_subject"]) == {"1", "2", "3"}
    page = pmx.markdown(res, "python scripts/proxy_mix_cmu.py --train t.zarr --mix m.zarr")
    assert "## Protocol" in page and f"**Chosen: {res['chosen']}.**" in page
    assert "Regenerate: `python scripts/proxy_mix_cmu.py --train t.zarr --mix m.zarr`." in page


def test_frames_without_a_subject_join_every_fold(three_subjects, tmp_path):
    from aomitsuba.bake.bake import bake
    from aomitsuba.character import load_character
    from aomitsuba.motion.synth import synthesize
    from experiments import proxy_synthetic
    extra = tmp_path / "synth.zarr"
    bake(load_character("procedural"), [synthesize(frames=20, seed=8, classes=("walk", "reach"))], extra,
         spp=4, replicates=2)
    res = proxy_synthetic.run(three_subjects[0], extra, log=lambda s: None)
    assert set(res["rows"]) == {"real", "real + synthetic"} and "upper" not in res
    for s in ("1", "2", "3"):       # every held-out subject's fit saw the synthetic frames
        assert res["rows"]["real"]["per_subject"][s] != res["rows"]["real + synthetic"]["per_subject"][s]
    plain = pmx.run(three_subjects[0], extra, log=lambda s: None, name="synthetic")
    assert plain["rows"] == res["rows"]
    page = proxy_synthetic.markdown(res, "python scripts/proxy_synthetic_cmu.py --train t.zarr --synth s.zarr")
    assert page.startswith("# Proxy model: the synthetic library as extra training frames")
    assert "20 synthetic frames" in page and "in every fold" in page
