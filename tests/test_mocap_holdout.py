import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from model_data import smooth

from experiments import mocap_holdout

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "mocap_holdout.py"


def _script(*args):
    """scripts/mocap_holdout.py run as a user runs it (the argparse shim over
    experiments.mocap_holdout)."""
    return subprocess.run([sys.executable, str(SCRIPT), *map(str, args)], capture_output=True, text=True)


def _write(path, x, ao, seq, labels, attrs):
    np.savez(path, ao=ao, std_error=np.full_like(ao, 0.001), features=x, frame_index=np.arange(len(x)),
             labels=labels, sequence=seq, attrs=json.dumps(attrs))
    return path


def test_scores_every_model_per_clip(tmp_path):
    x, ao, seq = smooth(f=600, v=40)
    tr, te = seq < 4, seq >= 4
    clips = np.where(seq[te] == 4, "jump", "kick")
    attrs = {"spp": 256, "character_hash": "abc"}
    train = _write(tmp_path / "train.npz", x[tr], ao[tr], seq[tr], np.full(tr.sum(), "walk"), attrs)
    test = _write(tmp_path / "test.npz", x[te], ao[te], seq[te], clips, {**attrs, "spp": 4096})
    out = tmp_path / "mocap"
    p = _script("--train", train, "--test", test, "--out", out)
    assert p.returncode == 0, p.stderr
    res = json.loads(out.with_suffix(".json").read_text())
    assert [m["model"] for m in res["models"]] == [n for n, _ in mocap_holdout.MODELS
                                                   if not n.startswith("regional")]  # no character
    assert list(res["clips"]) == list(dict.fromkeys(clips))
    by = {m["model"]: m for m in res["models"]}
    for m in res["models"]:
        per = m["per_clip"]
        weights = [res["clips"][c]["frames"] for c in per]
        assert np.average(list(per.values()), weights=weights) == pytest.approx(m["mean_abs_error"])
    assert by["clustered(5,5)"]["mean_abs_error"] < by["static"]["mean_abs_error"]
    assert res["gt_noise"] == pytest.approx(0.001)
    assert "| kick |" in out.with_suffix(".md").read_text()


def test_pose_distances_match_brute_force():
    from experiments.poses import nearest_pose_distance, sq_distances
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(300, 7)), rng.normal(size=(40, 7))
    d = np.linalg.norm(b[:, None] - a[None], axis=-1)
    assert np.allclose(sq_distances(b, a), d ** 2) and sq_distances(a[:5], a[:5]).min() >= 0.0
    assert np.allclose(nearest_pose_distance(a, b, block=16), d.min(1))


def test_other_character_is_refused(tmp_path):
    x, ao, seq = smooth(f=200, v=20)
    a = _write(tmp_path / "a.npz", x, ao, seq, np.full(len(x), "walk"), {"character_hash": "abc"})
    b = _write(tmp_path / "b.npz", x, ao, seq, np.full(len(x), "walk"), {"character_hash": "xyz"})
    p = _script("--train", a, "--test", b, "--out", tmp_path / "o")
    assert p.returncode == 1 and "another character" in p.stderr and "Traceback" not in p.stderr
    assert not (tmp_path / "o.md").exists()


def test_figure_draws_gt_and_models_on_a_baked_set(tmp_path):
    from aomitsuba.bake.bake import bake
    from aomitsuba.character import load_character
    from aomitsuba.motion.synth import synthesize
    character = load_character("procedural")
    ds = tmp_path / "ds.zarr"
    bake(character, [synthesize(frames=64, seed=3, classes=("walk", "crouch")).subset(slice(0, 64, 2))],
         ds, spp=4, replicates=2)
    res, fitted = mocap_holdout.run(ds, ds)
    m = res["models"][0]
    assert 0 < m["hands"] and 0 < m["no_hands"] and m["locomotion_no_hands"] == pytest.approx(
        m["no_hands"], rel=0.5)  # the walk frames are a subset here
    assert "without hands" in mocap_holdout.markdown(res)
    out = tmp_path / "fig.png"
    mocap_holdout.figure(ds, fitted, out, clips=("walk", "crouch"))
    from PIL import Image
    w, h = Image.open(out).size
    assert w > 4 * h / 2 and h > 200  # 2 rows of 9 panels
