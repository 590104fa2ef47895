"""The sphere-share report (experiments.proxy_share): its run and its page."""

from experiments import proxy_share


def test_run_scores_every_share_and_the_page_marks_the_default(three_subjects, monkeypatch):
    monkeypatch.setattr(proxy_share, "TARGET_FPS", 0.0)        # every share "fast": the largest wins
    r = proxy_share.run(*three_subjects, shares=(1.0, 0.7), log=lambda s: None)
    full, cut = r["rows"]
    assert r["default"] == 1.0 and full["share"] == 1.0 and cut["share"] == 0.7
    assert cut["listed_per_vertex"] < full["listed_per_vertex"] and cut["pairs_per_vertex"] < full["pairs_per_vertex"]
    assert full["cells"] == 1 and cut["cells"] >= 1
    for row in r["rows"]:
        assert 0 < row["inner"] < 1 and 0 < row["held_out"]["mean_abs_error"] < 1 and row["frames_per_s"] > 0
    page = proxy_share.markdown(r, "python scripts/proxy_share_cmu.py")
    assert "| **1.0** |" in page and "| 0.7 |" in page and "Protocol" in page and "Default: share 1.0" in page
    r["default"] = None
    assert "No share reached" in proxy_share.markdown(r, "cmd")
