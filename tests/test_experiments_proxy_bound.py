"""The proxy model's floor report (experiments.proxy_bound): its page."""

import pytest

from experiments.proxy_bound import markdown


def test_markdown_lists_every_fit_and_the_targets():
    rows = {k: {"mean_abs_error": e, "hands": 2 * e, "walk": e / 2, "per_subject": {"1": e, "3": e}}
            for k, e in (("held out", 0.0254), ("subject seen", 0.02), ("fitted on the test frames", 0.015))}
    page = markdown({"train": "a.zarr", "test": "b.zarr", "frames": 328, "gt_noise": 0.001, "rows": rows},
                    "python scripts/proxy_bound_cmu.py", {"error": 0.02, "hands": 0.04, "walk": 0.012})
    assert "| held out | 0.0254 | 0.0508 | 0.0127 | s1 0.0254, s3 0.0254 |" in page
    assert "| fitted on the test frames | 0.0150 |" in page and "| target (issue 14) | 0.020 | 0.040 | 0.012 |" in page
    assert "Protocol" in page and "least squares" in page and "every fit's loss: squared." in page


@pytest.mark.parametrize("loss", ["squared", "absolute"])
def test_run_scores_each_subject_held_out_seen_and_on_its_own_frames(three_subjects, loss):
    from experiments.proxy_bound import run
    r = run(*three_subjects, loss=loss, log=lambda s: None)
    assert r["loss"] == loss and r["frames"] == 48 and set(r["rows"]) == {"held out", "subject seen", "fitted on the test frames"}
    held, own = r["rows"]["held out"], r["rows"]["fitted on the test frames"]
    assert set(held["per_subject"]) == {"1", "2", "3"}
    assert own["mean_abs_error"] < held["mean_abs_error"]   # fitted on the scored frames
    for row in r["rows"].values():
        assert 0 < row["hands"] < 1 and 0 < row["walk"] < 1
