"""The measurement steps of ``aomitsuba validate``, in the order ``run_validation`` runs them.

Each is a function of the fixed :class:`Run` and the records of the steps before it, returning
its own record (a :class:`Step` dataclass: its ``metrics.json`` sections, threshold values and
skipped sections, plus the fields later steps and the page read):

1. :func:`reference` (Run) -> :class:`Reference`: the reference bake of test frames;
2. :func:`accuracy` (Run, Reference) -> :class:`Accuracy`;
3. :func:`views` (Run, Reference) -> :class:`Views`: image comparisons;
4. :func:`speed_accuracy` (Run, Reference, Accuracy) -> :class:`SpeedAccuracy` (+ Table 1 analog);
5. :func:`stability` (Run, Reference, Accuracy, SpeedAccuracy) -> :class:`Stability`.

The page (:mod:`aomitsuba.validate.page`) only renders these records."""

from .accuracy import Accuracy, accuracy
from .context import Run, Step
from .reference import Reference, reference
from .robustness import Stability, stability
from .speed import SpeedAccuracy, speed_accuracy
from .views import Views, views

__all__ = ["Accuracy", "Reference", "Run", "SpeedAccuracy", "Stability", "Step", "Views", "accuracy",
           "reference", "speed_accuracy", "stability", "views"]
