"""The walks-only report (experiments.proxy_walks): its fits, scores and page."""

import numpy as np
import pytest

from aomitsuba.errors import AomitsubaError
from experiments import proxy_walks as pw


@pytest.fixture(scope="module")
def walkers(tmp_path_factory):
    """(train, test) of synthetic walks and reaches on the procedural character, two subjects
    by sequence, each walking (even frames train, odd test; 4 spp)."""
    from aomitsuba.bake.bake import bake
    from aomitsuba.character import load_character
    from aomitsuba.motion.synth import synthesize
    d = tmp_path_factory.mktemp("walkers")
    m = synthesize(frames=240, seed=5, classes=("walk", "reach"))
    walk = m.labels == "walk"
    half = np.cumsum(walk) > walk.sum() // 2          # the walks' second half: subject 2
    m.labels = np.array([f"{c}:s{1 + int(h if w else q % 2)}" for c, q, w, h in zip(m.labels, m.sequence, walk, half)])
    ch = load_character("procedural")
    bake(ch, [m.subset(slice(0, None, 2))], d / "train.zarr", spp=4, replicates=2)
    bake(ch, [m.subset(slice(1, None, 2))], d / "test.zarr", spp=4, replicates=2)
    return d / "train.zarr", d / "test.zarr"


def test_a_fold_without_other_walkers_is_refused(three_subjects):
    with pytest.raises(AomitsubaError, match="walking training frames of another subject"):
        pw.run(*three_subjects, log=lambda s: None)


def test_run_scores_each_fit_at_both_shares_on_the_walking_frames(walkers):
    res = pw.run(*walkers, log=lambda s: None)
    assert set(res["rows"]) == {f"{f} ({s})" for f in pw.FITS for s in pw.SHARES}
    walkers = list(res["walk_test_frames"])
    assert walkers and all(n > 0 for n in res["walk_test_frames"].values())
    for share in pw.SHARES:
        rows = {f: res["rows"][f"{f} ({share})"] for f in pw.FITS}
        for r in rows.values():
            assert 0 < r["walk"] < 0.5 and list(r["per_subject"]) == walkers
        # walks only trains on fewer frames than all motion; seeing the subject adds its walks
        assert rows["walks only, held out"]["training_frames"] < rows["all motion, held out"]["training_frames"]
        assert rows["walks only, subject seen"]["training_frames"] > rows["walks only, held out"]["training_frames"]
        n = np.array([res["walk_test_frames"][s] for s in walkers], float)
        pooled = sum(rows["all motion, held out"]["per_subject"][s] * k for s, k in zip(walkers, n)) / n.sum()
        assert abs(pooled - rows["all motion, held out"]["walk"]) < 1e-6
    page = pw.markdown(res, "python scripts/proxy_walks_cmu.py --train t.zarr --test s.zarr")
    assert "## Protocol" in page and "| target (issue 14) | 0.012 |" in page and "Lowest held out:" in page
