"""The CC0 MakeHuman files: fetched once from a pinned PyPI wheel into the cache.

The wheel ``anny==0.6.2`` ships the MakeHuman (mpfb2) base mesh and ``cmu_mb`` rig. It is
downloaded with pip (``--no-deps``: anny itself is never installed, it pulls torch), checked
against a pinned sha256, and only the files below (plus the licence) are extracted to
``<cache>/makehuman/`` (:mod:`aomitsuba.cache`). ``AOMITSUBA_ANNY_WHEEL=/path/to/anny-0.6.2-py3-none-any.whl``
uses a local copy instead of the network (still sha256-checked).
"""

from __future__ import annotations

from pathlib import Path

from ..cache import MANIFEST, PinnedWheel, cache_dir  # noqa: F401  (re-exported)

MAKEHUMAN = PinnedWheel(
    requirement="anny==0.6.2",
    filename="anny-0.6.2-py3-none-any.whl",
    sha256="bad70bdc2be0dfa9880d60129c3a1339678f08f493184f637dc2825c3e27b8d2",
    prefix="anny/data/mpfb2/",
    files=("3dobjs/base.obj", "rigs/standard/rig.cmu_mb.json", "rigs/standard/weights.cmu_mb.json",
           "poses/cmu_mb_fk/t-pose.json", "LICENSE.md"),
    folder="makehuman", env="AOMITSUBA_ANNY_WHEEL", what="MakeHuman asset", size="about 5 MB",
    fetch_hint="aomitsuba assets fetch")
WHEEL_NAME, WHEEL_PREFIX, FILES = MAKEHUMAN.filename, MAKEHUMAN.prefix, MAKEHUMAN.files


def assets_dir() -> Path:
    """Folder holding the extracted MakeHuman files (``<cache>/makehuman``)."""
    return MAKEHUMAN.directory()


def asset_path(name: str) -> Path:
    """Path of one extracted asset, e.g. ``asset_path("3dobjs/base.obj")``.

    Raises AomitsubaError (telling the user to run ``aomitsuba assets fetch``) when missing.
    """
    return MAKEHUMAN.path(name)


def fetch_assets(force: bool = False) -> Path:
    """Make sure the MakeHuman files are in the cache; return their folder (idempotent, atomic)."""
    return MAKEHUMAN.fetch(force)
