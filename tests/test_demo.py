"""The main job runs end to end (small: the procedural character, a few CMU frames, low spp):
bake, --auto selection among the regional family and the proxy model, the three exports,
validation on the held-out subject. `make demo` is the full-size run (README)."""

import json

from aomitsuba.demo import DemoPlan, run_demo


def test_demo_runs_end_to_end(tmp_path):
    plan = DemoPlan(train_fps=0.5, test_fps=1.0, spp=8, grid_clusters=(2,), grid_dims=(2,))
    report = run_demo(tmp_path / "out", character="procedural", plan=plan, data=tmp_path / "data", browser=False)
    assert report.is_file()
    m = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert m["protocol"]["kind"] == "hold_out" and m["protocol"]["hold_out"] == ["*:s3"]
    assert m["model"]["estimator"] in ("ProxyAO", "RegionalAO")
    assert {p.suffix for p in (tmp_path / "out").iterdir()} >= {".aoz", ".glb", ".glsl", ".npz", ".html"}
    assert isinstance(m["passed"], bool)
