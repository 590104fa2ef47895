"""The model protocol: what every estimator of this package offers the stages after it.

Files (:mod:`.io`), every export format, the viewer, validation and the CLI use a model only
through these names, never through its type, so a new model family is one estimator module
(registered in ``aomitsuba.model.ESTIMATORS``) plus, for export, one family module registered
with ``aomitsuba.export.family``.

Class attributes
    ``family`` : str
        the export family: ``"clustered"`` (the fitted-state contract of :mod:`.state`:
        ``ClusteredAO``, ``RegionalAO`` and the baselines) or ``"proxy"`` (``ProxyAO``).
    ``input_kind`` : str
        what ``predict`` takes: ``"pose"`` (pose features [F,P]) or ``"skin"`` (skinning
        matrices [F,12J], :func:`~.spheres.skin_inputs`).

Methods (scikit-learn's ``get_params``/``set_params``/``clone`` besides)
    ``fit(X, ao, sample_weight=None, groups=None) -> self``
    ``predict(X) -> ndarray [F,V] float32`` in [0,1]
    ``summary() -> str``: the fitted configuration in one line.
    ``grid() -> (K, D)``: pose clusters and reduced dims, ``(None, None)`` where the family
        has none.
    ``n_bytes() -> int``: bytes a renderer needs besides the mesh and its skin (float32).
    ``file_state() -> dict[str, ndarray]``: the fitted arrays a model file stores.
    ``file_params() -> dict``: the constructor parameters a model file stores (JSON-able).
    ``from_file_state(params, arrays, meta, version, where)`` (classmethod): the fitted
        estimator back from those, checked, with one-line errors naming ``where``.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

#: the families models belong to (each has an export module: ``aomitsuba.export.<family>``)
FAMILIES = ("clustered", "proxy")
#: the input kinds ``predict`` takes
INPUT_KINDS = ("pose", "skin")
#: the methods every estimator class defines
METHODS = ("fit", "predict", "summary", "grid", "n_bytes", "file_state", "file_params", "from_file_state")


class AOModel(Protocol):
    """A fitted aomitsuba estimator (the module docstring says what each name means)."""

    family: str
    input_kind: str

    def fit(self, X, ao, sample_weight=None, groups=None) -> "AOModel": ...
    def predict(self, X) -> np.ndarray: ...
    def summary(self) -> str: ...
    def grid(self) -> tuple[int | None, int | None]: ...
    def n_bytes(self) -> int: ...
    def file_state(self) -> dict[str, np.ndarray]: ...
    def file_params(self) -> dict: ...


def missing(cls) -> list[str]:
    """The protocol's names estimator class ``cls`` lacks or gets wrong (empty: it conforms)."""
    out = [n for n in METHODS if not callable(getattr(cls, n, None))]
    if getattr(cls, "family", None) not in FAMILIES:
        out.append(f"family (one of {', '.join(FAMILIES)})")
    if getattr(cls, "input_kind", None) not in INPUT_KINDS:
        out.append(f"input_kind (one of {', '.join(INPUT_KINDS)})")
    return out
