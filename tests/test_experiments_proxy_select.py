"""The nested sphere choice: its per-subject statistics fit what ProxyAO fits."""

import numpy as np

from aomitsuba.character.procedural import build_procedural
from aomitsuba.model import ProxyAO
from aomitsuba.model.proxy import ridge_coef
from aomitsuba.model.spheres import ProxyRig, design, features, skin_inputs
from aomitsuba.motion.synth import synthesize
from experiments.proxy_select import INNER_RIDGE, _mae, _subject_stats


def test_pooled_subject_statistics_give_the_proxy_fit():
    ch = build_procedural()
    rig = ProxyRig.of(ch, vertices_per_sphere=80)
    x = skin_inputs(ch, synthesize(frames=30, seed=2))
    g = features(rig, x)
    rng = np.random.default_rng(0)
    ao = np.clip(0.9 - 0.5 * design(g)[..., 1:].sum(-1) + 0.02 * rng.normal(size=g.shape[:2]), 0, 1)
    ao = ao.astype(np.float32)
    subjects = np.repeat([1, 2, 3], 10)
    stats = _subject_stats(g, ao, subjects)
    keep = subjects != 3
    xtx = stats[1][0] + stats[2][0]
    xty = stats[1][1] + stats[2][1]
    coef = ridge_coef(xtx, xty, INNER_RIDGE, keep.sum())
    ref = ProxyAO(rig, ridge=INNER_RIDGE, sphere_share=1.0, monotone=False, mirror=False,
                  loss="squared").fit(x[keep], ao[keep])
    np.testing.assert_allclose(coef, ref.coef_, atol=1e-4)
    want = np.abs(ref.predict(x[~keep]) - ao[~keep]).mean()
    assert abs(_mae(coef, g[~keep], ao[~keep]) - want) < 1e-4
