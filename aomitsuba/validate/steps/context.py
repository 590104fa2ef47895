"""What every measurement step of a validation run is given (:class:`Run`) and hands back
(:class:`Step`), and the small helpers they share."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..settings import Settings

NO_SPLIT_WHY = "no class has two or more sequences, so none can be held out"
NO_SPLIT = f"no training split ({NO_SPLIT_WHY})"


@dataclass(frozen=True)
class Run:
    """The fixed inputs of one validation run, the same for every step.

    ``inputs``: :class:`~aomitsuba.validate.inputs.Inputs`; ``test``/``train``: [F] bool masks
    (``train`` = ~``test``); ``img``: the folder of the report's pictures."""

    inputs: object
    settings: Settings
    out: Path
    img: Path
    test: np.ndarray
    train: np.ndarray

    def rel(self, name: str) -> tuple[Path, str]:
        """(file to write, the page's relative link) of picture ``name``."""
        return self.img / name, f"img/{name}"

    @property
    def split(self) -> bool:
        """True when there are training frames (False: the model is validated as given)."""
        return bool(self.train.any())


@dataclass(kw_only=True)
class Step:
    """What every step returns besides its own fields, merged by ``run_validation`` in step order.

    ``metrics``: the ``metrics.json`` sections it measured, in the order they appear;
    ``values``: threshold name -> measured value (for :func:`~aomitsuba.validate.thresholds.judge`);
    ``skipped``: section -> reason, for the sections that refit on training frames when there
    are none; ``skipped_thresholds``: threshold -> reason, for the thresholds they would have
    measured (reported with ``passed`` None)."""

    metrics: dict = field(default_factory=dict)
    values: dict = field(default_factory=dict)
    skipped: dict = field(default_factory=dict)
    skipped_thresholds: dict = field(default_factory=dict)

    def skip(self, section: str, what: str, thresholds=()) -> str:
        """Record that ``section`` (which refits ``what`` on the training frames) is skipped for
        want of a training split, and the thresholds it would have measured; returns the reason."""
        reason = f"refits {what} on training frames: there are none ({NO_SPLIT_WHY})"
        self.skipped[section] = reason
        for name in thresholds:
            self.skipped_thresholds[name] = reason
        return reason

    def finish(self, cls, **fields):
        """A ``cls`` (a Step subclass) of ``fields`` and this record's metrics, values and skips
        (a step fills a plain Step while it measures, then returns its own record)."""
        return cls(**fields, metrics=self.metrics, values=self.values, skipped=self.skipped,
                   skipped_thresholds=self.skipped_thresholds)


def spread(n_total: int, n: int) -> np.ndarray:
    """n indices spread evenly over range(n_total) (all of them if n >= n_total)."""
    if n >= n_total:
        return np.arange(n_total)
    return np.unique(np.round(np.linspace(0, n_total - 1, n)).astype(np.int64))


def shape(model) -> tuple[int | None, int | None]:
    """(K, D) of a fitted model's state; (None, None) for the proxy model (no pose clusters)."""
    return model.grid()


def label(model) -> str:
    """The model's configuration in a few characters: ``K5 D5``, or its family and summary
    (``proxy (95 spheres, ...)``) where it has no clusters."""
    k, d = shape(model)
    return f"{model.family} ({model.summary()})" if k is None else f"K{k} D{d}"

