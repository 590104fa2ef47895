"""Table 1 on real motion held out by subject: every test frame is scored by models that never
saw its subject; the pooled, per-subject and per-class figures agree; bad inputs are refused."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from model_data import smooth

from aomitsuba.errors import AomitsubaError
from aomitsuba.model import StaticAO
from experiments import subject_holdout as sh

SUBJECT_OF_SEQ = {0: "walk:s1", 1: "walk:s1", 2: "dance:s2", 3: "dance:s2", 4: "walk:s3", 5: "walk:s3"}


def _write(path, x, ao, seq, spp):
    labels = np.array([SUBJECT_OF_SEQ[s] for s in seq])
    np.savez(path, ao=ao, std_error=np.full_like(ao, 0.001), features=x, frame_index=np.arange(len(x)),
             labels=labels, sequence=seq, attrs=json.dumps({"spp": spp, "character_hash": "abc"}))
    return path


@pytest.fixture(scope="module")
def sets(tmp_path_factory):
    d = tmp_path_factory.mktemp("sh")
    x, ao, seq = smooth(f=600, v=40)
    tr, te = np.arange(600) % 2 == 0, np.arange(600) % 2 == 1
    return (_write(d / "train.npz", x[tr], ao[tr], seq[tr], 128),
            _write(d / "test.npz", x[te], ao[te], seq[te], 4096), (x, ao, seq, tr, te))


def test_each_subject_is_scored_by_models_that_never_saw_it(sets):
    train, test, (x, ao, seq, tr, te) = sets
    res = sh.run(train, test, grid=(2,), log=lambda s: None)
    assert res["subjects"] == [1, 2, 3]
    rows = {(r["method"], r["clusters"]): r for r in res["rows"]}
    static = rows[("static", None)]
    subj = np.array([int(SUBJECT_OF_SEQ[s][-1]) for s in seq])
    for s in (1, 2, 3):   # the static model of fold s is the mean AO of the other subjects
        fit = StaticAO().fit(x[tr & (subj != s)], ao[tr & (subj != s)])
        want = np.abs(fit.predict(x[te & (subj == s)]) - ao[te & (subj == s)]).mean()
        assert static["per_subject"][str(s)] == pytest.approx(want, rel=1e-5)
    n = {s: int((te & (subj == s)).sum()) for s in (1, 2, 3)}
    for r in res["rows"]:
        pooled = sum(r["per_subject"][str(s)] * n[s] for s in n) / sum(n.values())
        assert r["mean_abs_error"] == pytest.approx(pooled, rel=1e-6)
        assert set(r["per_class"]) == {"walk", "dance"}
    assert rows[("clustered", 2)]["paper"] is None and rows[("static", None)]["bytes"] > 0


def test_refusals(sets, tmp_path):
    train, test, (x, ao, seq, tr, te) = sets
    noisy = _write(tmp_path / "noisy.npz", x[te], ao[te], seq[te], 256)
    with pytest.raises(AomitsubaError, match="spp is 256"):
        sh.run(train, noisy, grid=(2,), log=lambda s: None)
    plain = tmp_path / "plain.npz"
    np.savez(plain, ao=ao[te], std_error=np.full_like(ao[te], 0.001), features=x[te],
             frame_index=np.arange(te.sum()), labels=np.full(te.sum(), "walk"), sequence=seq[te],
             attrs=json.dumps({"spp": 4096, "character_hash": "abc"}))
    with pytest.raises(AomitsubaError, match="subjects"):
        sh.run(train, plain, grid=(2,), log=lambda s: None)


def test_script_writes_the_report_with_its_protocol(sets, tmp_path):
    train, test, _ = sets
    out = tmp_path / "t1"
    p = subprocess.run([sys.executable, str(Path(__file__).parents[1] / "scripts" / "table1_cmu.py"),
                        "--train", str(train), "--test", str(test), "--out", str(out)],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    md = out.with_suffix(".md").read_text()
    assert "Protocol (fixed before any score was seen)" in md and "Leave one subject out" in md
    assert "| clustered(5,5) |" in md and "What the paper's (5,5) reaches" in md
    res = json.loads(out.with_suffix(".json").read_text())
    assert len([r for r in res["rows"] if r["method"] == "clustered"]) == 9
    assert out.with_suffix(".png").stat().st_size > 10_000       # the error-bytes chart
    png = out.with_suffix(".png").read_bytes()
    out.with_suffix(".png").unlink()
    p = subprocess.run([sys.executable, str(Path(__file__).parents[1] / "scripts" / "table1_cmu.py"),
                        "--train", "-", "--test", "-", "--out", str(out), "--replot"],
                       capture_output=True, text=True)
    assert p.returncode == 0 and out.with_suffix(".png").read_bytes()[:8] == png[:8]
