"""``aomitsuba validate``: pictures and numbers that decide whether a fitted AO model is good.

:func:`run_validation` works on :class:`~aomitsuba.validate.inputs.Inputs` and writes into OUT:

- ``report.html`` (+ ``img/``): self-contained, relative links only;
- ``metrics.json``: every number of the report and each threshold's verdict;
- ``screenshot.png``: the page as headless Chromium shows it (when Chromium is installed).

Layout: this module chooses the test frames (the protocol below) and wires the measurement
steps of :mod:`aomitsuba.validate.steps` (reference bake, accuracy, views, speed-accuracy,
stability; each returns a dataclass record) to the verdict and to the page
(:mod:`aomitsuba.validate.page`, which only renders the records); :class:`Settings` lives in
:mod:`aomitsuba.validate.settings`.

Protocol. The dataset's sequences are split (:func:`~aomitsuba.validate.stability.holdout_split`,
by default the last quarter of each class's sequences is the test set), or, with
``Settings.hold_out`` (CLI ``--hold-out``), the test set is exactly the frames whose label matches
one of its glob patterns (:func:`~aomitsuba.validate.stability.label_holdout`, e.g. ``*:s3``: one
subject of motion capture labelled ``<class>:s<subject>``) and every other frame trains; a pattern
that matches no label, or patterns that match every frame, are an error. The model *as given* is
scored on the test frames; since it may have been fitted on all of the dataset, its
configuration is also *refitted* on the training sequences alone and scored on the same test
frames (both must pass). Every method of the speed-accuracy chart and the stability suite is
refitted the same way, each fit given the training frames' sequence ids as ``groups`` (ridge
lambdas cross-validated over whole sequences, as ``aomitsuba fit`` does). The chart's errors are measured against a reference bake of a subset
of the test frames at ``ref_spp`` (>= 4096 by default), with its own seed, so the models'
errors are not flattered by the training data's own noise pattern.

A dataset that cannot be split (no class has two or more sequences, e.g. a test set of a single
clip; only without ``hold_out``) validates the model as given on all of its frames: its accuracy,
the reference bake, the image views, the transitions, the extrapolation study and the timings
(the model and the GT bake on the chart) still run; every section that refits on training frames
(the refitted configuration, the static baseline, the chart's other methods, the held-out class,
noisy GT, clusters x dims and tiny-cluster studies) is skipped. ``metrics["skipped"]`` and the page
say which and why; their thresholds are reported as skipped (``passed`` None, with ``skipped``:
the reason), and ``metrics["passed"]`` is decided by the measured ones. ``metrics["protocol"]``
states the protocol used (kind, patterns, test/train frames and sequences).
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from .. import atomic
from ..errors import AomitsubaError
from ..plain import json_safe, versions
from . import stability
from .browser import check_report, find_chromium
from .page import error_regions, write_page
from .settings import Settings
from .steps import Run, accuracy, reference, speed_accuracy, views
from .steps import stability as stability_step
from .steps.context import NO_SPLIT
from .thresholds import judge, load_thresholds

__all__ = ["Settings", "error_regions", "run_validation"]


def _write_json(path: Path, data) -> None:
    atomic.write_text(path, json.dumps(json_safe(data), indent=2, allow_nan=False) + "\n")


def _split(inp, s: Settings) -> tuple[np.ndarray, dict]:
    """[F] bool test mask and the protocol that chose it (see the module docstring)."""
    labels, seq = inp.labels, inp.sequence
    if s.hold_out:
        test = stability.label_holdout(labels, s.hold_out)
        kind = "hold_out"
        how = (f"test frames: those labelled {', '.join(s.hold_out)} (label globs); "
               "training frames: all others")
    else:
        test = stability.holdout_split(labels, seq, s.test_fraction)
        kind = "sequence_split"
        how = (f"test frames: per class, the last {100 * s.test_fraction:g} % of its sequences (rounded up, "
               "at least one, never all); training frames: the other sequences")
        if not test.any():
            test = np.ones(len(labels), bool)
            kind = "none"
            how = (f"{NO_SPLIT}: the model is validated as given on all frames, and the sections "
                   "that refit on training frames are skipped")
    train = ~test
    protocol = {"kind": kind, "description": how, "hold_out": list(s.hold_out),
                "test_fraction": s.test_fraction if kind == "sequence_split" else None,
                "test_frames": int(test.sum()), "train_frames": int(train.sum()),
                "test_sequences": int(len(np.unique(seq[test]))),
                "train_sequences": int(len(np.unique(seq[train]))),
                "sequences_in_both": int(len(np.intersect1d(seq[test], seq[train]))),
                "test_labels": [str(c) for c in np.unique(labels[test])]}
    return test, protocol



def run_validation(inputs, out, settings: Settings | None = None, thresholds: dict | None = None,
                   command: str = "") -> dict:
    """Run every step, write the report folder, return metrics (``metrics["passed"]``).

    The steps (:mod:`aomitsuba.validate.steps`) run in order, each given the records of those
    before it; their ``metrics`` sections join ``metrics.json`` in that order after
    ``protocol``, their threshold values are judged together, and the page
    (:mod:`aomitsuba.validate.page`) is written once everything is measured."""
    s = settings or Settings()
    s.check()
    limits = thresholds or load_thresholds(None)
    test, protocol = _split(inputs, s)  # before any work: a bad pattern is a one-line error
    out = Path(out)
    img = out / "img"
    img.mkdir(parents=True, exist_ok=True)
    for old in img.glob("*.png"):  # the previous run's pictures (names depend on the frames)
        old.unlink()
    if inputs.work is None:
        inputs.work = out / "_work"
    run = Run(inputs, s, out, img, test, ~test)
    metrics = {"protocol": protocol}
    timings = {}
    t_all = time.perf_counter()

    def timed(name, step, *args):
        t0 = time.perf_counter()
        record = step(run, *args)
        timings[name] = time.perf_counter() - t0
        return record

    ref = timed("reference", reference)
    acc = timed("accuracy", accuracy, ref)
    vw = timed("views", views, ref)
    sp = timed("speed_accuracy", speed_accuracy, ref, acc)
    st = timed("stability", stability_step, ref, acc, sp)
    steps = {"reference": ref, "accuracy": acc, "views": vw, "speed_accuracy": sp, "stability": st}

    values, skipped, skipped_thresholds = {}, {}, {}
    for record in steps.values():
        metrics.update(record.metrics)
        values.update(record.values)
        skipped.update(record.skipped)
        skipped_thresholds.update(record.skipped_thresholds)
    verdict = judge(values, limits)
    for name, reason in skipped_thresholds.items():  # not measured: no pass claimed
        assert verdict[name]["passed"] is None, name
        verdict[name]["skipped"] = reason
    passed = all(v["passed"] is not False for v in verdict.values())  # over the measured ones
    metrics["skipped"] = skipped
    metrics["thresholds"] = verdict
    metrics["passed"] = passed
    metrics["settings"] = asdict(s)
    metrics["command"] = command
    metrics["versions"] = versions()
    timings["total"] = time.perf_counter() - t_all
    metrics["timings_s"] = timings

    write_page(out / "report.html", run, metrics, steps, verdict, passed, skipped, command, timings["total"])
    _write_json(out / "metrics.json", metrics)
    if s.browser:
        _browser_check(out, metrics)
        _write_json(out / "metrics.json", metrics)
    return metrics


def _browser_check(out: Path, metrics: dict) -> None:
    if find_chromium() is None:
        metrics["browser"] = {"checked": False, "reason": "chromium not installed"}
        return
    r = check_report(out / "report.html", out / "screenshot.png")
    r["screenshot"] = "screenshot.png"
    metrics["browser"] = {"checked": True, **r}
    if r["broken"]:
        raise AomitsubaError(f"{out / 'report.html'}: images that do not load: {', '.join(r['broken'])}")
