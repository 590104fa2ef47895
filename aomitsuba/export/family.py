"""Export families: how each model family goes into every format (``.aoz``, glTF, GLSL, the
live step's host layout), and back.

A model says its family (``model.family``, :mod:`aomitsuba.model.protocol`); a file says it
too (the ``.aoz`` manifest's / glTF extras' ``kind``; files without one are "clustered").
The formats' modules (:mod:`.aoz`, :mod:`.gltf`, :mod:`.gltf_into`, :mod:`.host`,
:mod:`.exporter`) hold what every family shares (containers, meshes, skins, animations) and
ask the family's :class:`Family` for the rest, so they never switch on a model's type. A new
family is one module that builds a :class:`Family` and calls :func:`register`, imported by
``aomitsuba.export``'s ``__init__``: :mod:`.clustered` and :mod:`.proxy` are the two.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from ..errors import AomitsubaError, file_error

#: the kind files of the clustered family carry (or no kind: files from before kinds)
DEFAULT_KIND = "clustered"


@dataclass(frozen=True)
class Family:
    """The functions of one family (each takes the model, or a file's parts, and returns what
    the format's module assembles).

    name: the family (``model.family``, a file's ``kind``).
    aoz_content(model, fmt, scheme) -> (arrays, manifest fields): the ``.aoz``'s arrays by name
        and its manifest's entries besides format, schema_version and arrays.
    read_aoz(path, manifest, arrays) -> aoz.Aoz: the file's model, checked (one-line errors).
    shader_source(model, fmt, scheme) -> str: the GLSL vertex shader of ``export --format glsl``.
    gltf_coefficients(model, fmt, scheme) -> (QuantizedCoef, region [V] or None): what the
        ``_AO_COEF*`` attributes hold, and the region index where there are several.
    gltf_extras(model, q, names, blob, character, host_motion=None) -> dict: a ``.glb``'s
        ``meshes[0].extras`` ({"aomitsuba": ...}).
    into_extras(model, q, names, blob, character, rest_world) -> dict: the ``aomitsuba`` block
        of a user's file (``export --into``), ``rest_world`` [J,4,4] its joints at rest.
    read_gltf(path, info, arrays, flat, region, attributes) -> model: the model of an
        ``aomitsuba`` block, its decoded arrays, its coefficient columns side by side [V,4n],
        the region index [V] and the mesh's POSITION, NORMAL, JOINTS_0, WEIGHTS_0.
    host_layout(model, character, motion=None, rest_world=None) -> dict: the live step's
        layout (:mod:`.host`) without the bone names.
    gltf_layout(info, arrays, host) -> dict: that layout's model part read back from a glTF
        file's block, its decoded arrays and host arrays.
    trim(model, max_bytes, size) -> (model, steps): the model cut to fit ``max_bytes`` as
        ``size(model)`` counts it (AomitsubaError where the family cannot be trimmed).
    """

    name: str
    aoz_content: Callable
    read_aoz: Callable
    shader_source: Callable
    gltf_coefficients: Callable
    gltf_extras: Callable
    into_extras: Callable
    read_gltf: Callable
    host_layout: Callable
    gltf_layout: Callable
    trim: Callable


_FAMILIES: dict[str, Family] = {}


def register(family: Family) -> Family:
    """Make ``family`` the exporter of models and files of its name."""
    _FAMILIES[family.name] = family
    return family


def families() -> dict[str, Family]:
    """Every registered family by name."""
    return dict(_FAMILIES)


def of(model) -> Family:
    """The family that exports ``model`` (by its ``family``)."""
    name = getattr(model, "family", None)
    if name not in _FAMILIES:
        raise AomitsubaError(f"no exporter for {type(model).__name__} (family {name!r}; "
                             f"exported: {', '.join(sorted(_FAMILIES))})")
    return _FAMILIES[name]


def named(kind, where) -> Family:
    """The family of a file whose ``kind`` is given (None: :data:`DEFAULT_KIND`); a one-line
    error naming ``where`` for a kind this build does not read."""
    kind = DEFAULT_KIND if kind is None else kind
    if not isinstance(kind, str) or kind not in _FAMILIES:
        raise file_error(where, f"unknown model kind {kind!r} (this aomitsuba reads "
                                f"{', '.join(sorted(_FAMILIES))})")
    return _FAMILIES[kind]
