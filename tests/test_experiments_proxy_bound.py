"""The proxy model's floor report (aomitsuba.experiments.proxy_bound): its page."""

from aomitsuba.experiments.proxy_bound import markdown


def test_markdown_lists_every_fit_and_the_targets():
    rows = {k: {"mean_abs_error": e, "hands": 2 * e, "walk": e / 2, "per_subject": {"1": e, "3": e}}
            for k, e in (("held out", 0.0254), ("subject seen", 0.02), ("fitted on the test frames", 0.015))}
    page = markdown({"train": "a.zarr", "test": "b.zarr", "frames": 328, "gt_noise": 0.001, "rows": rows},
                    "python scripts/proxy_bound_cmu.py", {"error": 0.02, "hands": 0.04, "walk": 0.012})
    assert "| held out | 0.0254 | 0.0508 | 0.0127 | s1 0.0254, s3 0.0254 |" in page
    assert "| fitted on the test frames | 0.0150 |" in page and "| target (issue 14) | 0.020 | 0.040 | 0.012 |" in page
    assert "Protocol" in page and "least squares" in page
