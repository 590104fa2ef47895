"""Mirror frames (aomitsuba.model.mirror) and ProxyAO's fit on them."""

from dataclasses import replace

import numpy as np
import pytest

from aomitsuba.character.procedural import build_procedural
from aomitsuba.errors import AomitsubaError, ParameterError
from aomitsuba.model import ProxyAO
from aomitsuba.model.mirror import Mirror
from aomitsuba.model.spheres import ProxyRig, design, features, posed_vertices, skin_inputs
from aomitsuba.motion.synth import synthesize


@pytest.fixture(scope="module")
def setup():
    ch = build_procedural()
    rig = ProxyRig.of(ch, vertices_per_sphere=60)
    return ch, rig, skin_inputs(ch, synthesize(frames=40, seed=5))


def test_the_mirror_pairs_vertices_and_bones_of_a_symmetric_character(setup):
    ch, rig, x = setup
    m = Mirror.of(rig)
    n = len(rig.vertices)
    assert m.axis == 0 and np.array_equal(m.vertex[m.vertex], np.arange(n)) and np.array_equal(m.bone[m.bone], np.arange(len(m.bone)))
    np.testing.assert_allclose(rig.vertices[m.vertex] * [-1, 1, 1], rig.vertices, atol=1e-3 * m.scale)
    names = list(ch.skeleton.names)
    pairs = {names[j]: names[b] for j, b in enumerate(m.bone)}
    assert pairs["Hips"] == "Hips" and pairs["LeftArm"] == "RightArm" and pairs["RightUpLeg"] == "LeftUpLeg"
    # the mirror pose's skin is the mirror image of the pose's, and twice mirrored is the pose
    p, q = posed_vertices(rig, x[:6]), posed_vertices(rig, m.inputs(x[:6]))
    gap = np.linalg.norm(q - p[:, m.vertex] * [-1, 1, 1], axis=-1) / m.scale   # the skin weights: nearly symmetric
    unmirrored = np.linalg.norm(p - p[:, m.vertex] * [-1, 1, 1], axis=-1) / m.scale   # an asymmetric pose
    assert gap.mean() < 0.02 * unmirrored.mean() and np.median(gap) < 1e-4 and gap.max() < 2e-2
    assert m.error(rig, x[:6]) == pytest.approx(gap.mean(), rel=1e-6) and gap.mean() < 1e-3
    np.testing.assert_allclose(m.inputs(m.inputs(x)), x, atol=1e-6)
    ao = np.arange(12.0).reshape(2, 6)
    assert np.array_equal(Mirror(0, np.array([1, 0, 2, 3, 5, 4]), np.arange(2), 1.0).ao(ao)[0], [1, 0, 2, 3, 5, 4])


def test_an_asymmetric_skin_has_no_mirror(setup):
    _, rig, _ = setup
    v = rig.vertices.copy()
    v[v[:, 0] > 0.1, 2] += 0.05                                  # one side raised 5 cm
    with pytest.raises(AomitsubaError, match="not left-right symmetric"):
        Mirror.of(replace(rig, vertices=v))


def _ao(rig, x):
    """A left-right symmetric AO function of the pose (of the features, the same on both sides)."""
    g = design(features(rig, x))
    return np.clip(0.85 - 0.5 * g[..., 1:8].sum(-1) - 0.2 * g[..., 9], 0, 1).astype(np.float32)


def test_the_fit_with_mirror_frames_is_the_fit_on_both(setup):
    _, rig, x = setup
    ao = _ao(rig, x)
    m = ProxyAO(rig, sphere_share=1.0).fit(x, ao)
    assert m.mirrored_ and m.mirror == "auto"
    mm = Mirror.of(rig)
    both = ProxyAO(rig, sphere_share=1.0, mirror=False).fit(np.concatenate([x, mm.inputs(x)]),
                                                            np.concatenate([ao, mm.ao(ao)]))
    assert not both.mirrored_
    np.testing.assert_allclose(m.coef_, both.coef_, atol=1e-5)
    assert ProxyAO(rig, sphere_share=1.0, mirror=True).fit(x, ao).mirrored_
    plain = ProxyAO(rig, sphere_share=1.0, mirror=False).fit(x, ao)
    assert not np.allclose(plain.coef_, m.coef_)


def test_auto_fits_an_asymmetric_rig_without_and_true_refuses_it(setup):
    _, rig, x = setup
    v = rig.vertices.copy()
    v[v[:, 0] > 0.1, 2] += 0.05
    lop = replace(rig, vertices=v)
    ao = _ao(rig, x)
    assert not ProxyAO(lop, sphere_share=1.0).fit(x, ao).mirrored_
    with pytest.raises(AomitsubaError, match="not left-right symmetric"):
        ProxyAO(lop, sphere_share=1.0, mirror=True).fit(x, ao)
    with pytest.raises(ParameterError, match="mirror"):
        ProxyAO(rig, mirror="yes").fit(x, ao)


def test_files_record_the_mirror_parameter(setup, tmp_path):
    from aomitsuba.export import load_model_file
    from aomitsuba.export.aoz import save_aoz
    from aomitsuba.model.io import _checksum, save_model
    _, rig, x = setup
    m = ProxyAO(rig, sphere_share=1.0, mirror=False).fit(x, _ao(rig, x))
    assert load_model_file(save_model(m, tmp_path / "m.npz")).mirror is False
    save_aoz(m, tmp_path / "m.aoz", "u8")
    assert load_model_file(tmp_path / "m.aoz").mirror is False
    with np.load(tmp_path / "m.npz") as z:                       # a file from before the parameter
        arrays = dict(z)
    import json
    params = json.loads(str(arrays["params"]))
    del params["mirror"]
    arrays["params"] = np.array(json.dumps(params))
    arrays["checksum"] = np.array(_checksum({k: v for k, v in arrays.items() if k != "checksum"}))
    np.savez(tmp_path / "old.npz", **arrays)
    assert load_model_file(tmp_path / "old.npz").mirror is False


def test_skin_weights_that_break_the_symmetry_are_caught_on_the_posed_skin(setup, monkeypatch):
    from aomitsuba.model import mirror as mirror_module
    _, rig, x = setup
    monkeypatch.setattr(mirror_module.Mirror, "error", lambda self, rig, x: 0.01)   # 1 % of its size off
    ao = _ao(rig, x)
    assert not ProxyAO(rig, sphere_share=1.0).fit(x, ao).mirrored_
    with pytest.raises(AomitsubaError, match="skin weights not symmetric"):
        ProxyAO(rig, sphere_share=1.0, mirror=True).fit(x, ao)


def test_the_summary_says_whether_the_fit_used_mirror_frames(setup):
    _, rig, x = setup
    ao = _ao(rig, x)
    assert ProxyAO(rig, sphere_share=1.0).fit(x, ao).summary().endswith(", with mirror frames")
    plain = ProxyAO(rig, sphere_share=1.0, mirror=False).fit(x, ao)
    assert plain.summary() == rig.summary()
