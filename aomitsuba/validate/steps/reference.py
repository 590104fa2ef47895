"""Step 1: the reference bake of a subset of the test frames at ``ref_spp``, the truth the
thresholds, the speed-accuracy chart and the noise study score against."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...model.evaluate import mean_abs_error
from .context import Run, Step, spread


@dataclass(kw_only=True)
class Reference(Step):
    """``rows`` [N]: the baked test rows (spread over the test frames, independent of the model);
    ``ao``/``std_error`` [N,V] at ``ref_spp``; ``seconds_per_frame`` of that bake;
    ``worst_row``: the model's worst test frame against the dataset GT, ``worst_ao`` [V] its
    reference bake (for the pictures only). ``metrics``: {"reference"}."""

    rows: np.ndarray
    ao: np.ndarray
    std_error: np.ndarray
    seconds_per_frame: float
    worst_row: int
    worst_ao: np.ndarray


def reference(run: Run) -> Reference:
    """Bake ``settings.ref_frames`` test frames at ``settings.ref_spp`` (and the model's worst)."""
    inp, s = run.inputs, run.settings
    test_rows = np.flatnonzero(run.test)
    rows = test_rows[spread(len(test_rows), s.ref_frames)]  # model-independent: comparable runs
    ref, ref_se, ref_t = inp.bake(rows, s.ref_spp, "reference")
    # the model's worst test frame (against the dataset GT), for the pictures only
    frame_err = np.abs(inp.model.predict(inp.inputs_for(inp.model)[test_rows]) - inp.ao[test_rows]).mean(axis=1)
    worst = int(test_rows[np.argmax(frame_err)])
    worst_ao = inp.bake([worst], s.ref_spp, "reference", timed=False)[0][0]
    ds_gt = inp.ao[rows]
    metrics = {"reference": {"frames": [int(r) for r in rows], "spp": s.ref_spp,
                             "seconds_per_frame": ref_t, "mean_std_error": float(ref_se.mean()),
                             "dataset_gt_vs_reference": mean_abs_error(ds_gt, ref), "worst_frame": worst}}
    return Reference(rows=rows, ao=ref, std_error=ref_se, seconds_per_frame=ref_t, worst_row=worst,
                     worst_ao=worst_ao, metrics=metrics)
