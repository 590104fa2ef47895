"""The training-data report (experiments.proxy_data): clip phases, the training sets of a
fold, the fit from per-cell normal equations, the run and its page."""

import numpy as np
import pytest

from experiments import proxy_data as pd


def test_clip_positions_count_within_each_sequence():
    g = np.array([3, 3, 3, 1, 1, 3, 7])
    np.testing.assert_array_equal(pd.clip_positions(g), [0, 1, 2, 0, 1, 3, 0])


def test_training_sets_leave_the_held_subject_out_but_in_the_reference_row():
    sets = pd.training_sets([1, 3, 5, 6, 7], 5)
    assert [len(v) for v in sets.values()] == [4, 6, 4, 1, 1, 1, 1, 1]
    for name, subsets in sets.items():
        for keys in subsets:
            subj = {k[0] for k in keys if k != pd.MOCAP}
            assert (5 in subj) == name.startswith("5 subjects")
    assert {len({k[0] for k in keys}) for keys in sets["2 subjects"]} == {2}
    half = sets["4 subjects, 1/2 of the frames"][0]
    assert {k[1] for k in half} == {0, 2} and len(half) == 8
    assert pd.MOCAP in sets["4 subjects + DeepMimic"][0]


@pytest.fixture(scope="module")
def procedural():
    from aomitsuba.character import load_character
    from aomitsuba.model.spheres import ProxyRig, skin_inputs
    from aomitsuba.motion.synth import synthesize
    ch = load_character("procedural")
    x = skin_inputs(ch, synthesize(frames=40, seed=2, classes=("walk", "reach")))
    return ProxyRig.of(ch), x


def test_fit_cells_is_proxyao_default_fit_with_every_sphere(procedural):
    from aomitsuba.model.proxy import ProxyAO
    from experiments.proxy_features import row_stats, skin_design
    rig, x = procedural
    ao = np.random.default_rng(0).uniform(0.2, 0.9, size=(len(x), len(rig.vertices))).astype(np.float32)
    from aomitsuba.model.mirror import Mirror
    rows = np.arange(len(x))
    m = Mirror.of(rig)

    def cells(x, ao):
        return [row_stats(r, skin_design(rig, x), ao) for r in (rows[:15], rows[15:])]
    baked = cells(x, ao)
    np.testing.assert_allclose(pd.fit_cells(baked), ProxyAO(rig, sphere_share=1.0, mirror=False, loss="squared").fit(x, ao).coef_, atol=2e-5)
    both = baked + cells(m.inputs(x), m.ao(ao))
    np.testing.assert_allclose(pd.fit_cells(both), ProxyAO(rig, sphere_share=1.0, loss="squared").fit(x, ao).coef_, atol=2e-5)


def test_run_scores_every_training_set_and_writes_its_page(three_subjects, tmp_path):
    from aomitsuba.bake.bake import bake
    from aomitsuba.character import load_character
    from aomitsuba.motion.synth import synthesize
    bake(load_character("procedural"), [synthesize(frames=12, seed=9, classes=("walk",))], tmp_path / "mocap.zarr",
         spp=4, replicates=2)
    r = pd.run(*three_subjects, tmp_path / "mocap.zarr", log=lambda s: None)
    assert list(r["rows"]) == list(pd.training_sets([1, 2, 3], 1))
    rows = r["rows"]
    assert rows["2 subjects + DeepMimic"]["frames"] == rows["2 subjects"]["frames"] + 12
    assert rows["2 subjects, 1/4 of the frames"]["frames"] < rows["2 subjects, 1/2 of the frames"]["frames"] \
        < rows["2 subjects"]["frames"]
    assert rows["1 subject"]["frames"] < rows["2 subjects"]["frames"] < rows["3 subjects (test subject's training frames too)"]["frames"]
    for row in rows.values():
        assert 0 < row["mean_abs_error"] < 1 and set(row["per_subject"]) == {"1", "2", "3"}
    page = pd.markdown(r, "python scripts/proxy_data_cmu.py")
    assert "| 2 subjects + DeepMimic |" in page and "Protocol" in page and "| target (issue 14) |" in page
    assert f"{r['doubling_ratio']['frames']:.3f}" in page


def test_run_refuses_a_second_source_of_another_character(tmp_path, monkeypatch):
    from aomitsuba.errors import AomitsubaError
    monkeypatch.setattr(pd, "load_holdout", lambda a, b: type("D", (), {"ao_train": np.zeros((2, 5)),
                                                                        "skin_train": np.zeros((2, 24))})())
    monkeypatch.setattr(pd, "load_training_data", lambda p: (None, np.zeros((3, 7)), None, None, None, {}))
    monkeypatch.setattr(pd, "skin_inputs_of", lambda p, m: (np.zeros((3, 24)), None))
    with pytest.raises(AomitsubaError, match="another character"):
        pd.run("a", "b", tmp_path / "m.zarr")
