import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from model_data import smooth

from experiments import table1

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "table1.py"


def _script(*args):
    """scripts/table1.py run as a user runs it (the argparse shim over experiments.table1)."""
    return subprocess.run([sys.executable, str(SCRIPT), *map(str, args)], capture_output=True, text=True)


def _write(path, x, ao, seq, spp):
    np.savez(path, ao=ao, std_error=np.full_like(ao, 0.002), features=x, frame_index=np.arange(len(x)),
             labels=np.full(len(x), "walk"), sequence=seq, attrs=json.dumps({"spp": spp}))
    return path


@pytest.fixture(scope="module")
def sets(tmp_path_factory):
    d = tmp_path_factory.mktemp("t1")
    x, ao, seq = smooth(f=600, v=60)
    tr, te = seq < 4, seq >= 4            # held-out sequences
    return (_write(d / "train.npz", x[tr], ao[tr], seq[tr], 256),
            _write(d / "test.npz", x[te], ao[te], seq[te], 4096),
            _write(d / "test_low.npz", x[te], ao[te], seq[te], 1024))


def test_table1_on_a_tiny_synthetic_dataset(tmp_path, sets):
    train, test, _ = sets
    out = tmp_path / "table1"
    p = _script("--train", train, "--test", test, "--out", out)
    assert p.returncode == 0, p.stderr
    res = json.loads(out.with_suffix(".json").read_text())
    assert [(r["clusters"], r["dims"]) for r in res["grid"]] == [(k, d) for k in (5, 10, 15) for d in (5, 10, 15)]
    assert [b["method"] for b in res["baselines"]] == ["static", "global-linear"]
    assert res["train"]["spp"] == 256 and res["test"]["spp"] == 4096
    assert res["test"]["gt_noise"] == pytest.approx(0.002)
    r55 = res["grid"][0]
    assert r55["paper_error"] == 0.011 and r55["paper_mb"] == 4.5
    assert 0 < r55["mean_abs_error"] < res["baselines"][0]["mean_abs_error"]
    assert r55["bytes_per_vertex"] == pytest.approx(r55["bytes"] / 60)
    md = out.with_suffix(".md").read_text()
    assert 0 < r55["rrr_mean_abs_error"] < res["baselines"][0]["mean_abs_error"]
    assert "| 15 | 15 |" in md and "global-linear" in md and "nearest cluster" in md and "MLS, RRR" in md
    assert r55["regional_mean_abs_error"] is None     # the synthetic set names no character
    assert res["command"] == f"python scripts/table1.py --train {train} --test {test} --out {out}"


def test_table1_regional_column(tmp_path, sets, monkeypatch):
    train, test, _ = sets
    monkeypatch.setattr(table1, "dataset_regions", lambda meta, path, v: np.arange(v) % 3)
    res = table1.run(train, test, grid=(5,))
    r = res["grid"][0]
    assert 0 < r["regional_mean_abs_error"] < res["baselines"][0]["mean_abs_error"]
    assert r["regional_mb"] > r["mb"] and r["regional_fit_seconds"] > 0
    assert "| 5 | 5 |" in table1.markdown(res)


def test_table1_refuses_a_noisy_test_set(tmp_path, sets):
    train, _, low = sets
    p = _script("--train", train, "--test", low, "--out", tmp_path / "t")
    assert p.returncode == 1 and "needs >= 4096" in p.stderr and "Traceback" not in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "t.md").exists()
