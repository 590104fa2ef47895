"""The synthetic library as extra training frames beside real motion: inner cross-validation on
CMU training frames only.

New poses of the same actors buy nothing (``reports/proxy_mix_cmu``); new actors do
(``reports/proxy_data_cmu``). The synthetic library (:mod:`aomitsuba.motion.synth`) is motion no
CMU actor played, range-of-motion sweeps among it, and it ships with the package: if it stands
in for the motion a held-out actor brings, every user's fit could include it.

Protocol (fixed before any score was seen; no test frame is read):
- Data: ``data/cmu_train128.zarr`` (the CMU library, every 4th frame, 128 spp) and
  ``data/mh_synth_train128.zarr``: ``aomitsuba motion synth --frames 2454 --classes
  walk,run,skip,reach,crouch,rom --seed 0`` (as many frames as the real set, six classes alike),
  baked on the same character at 128 spp. The spheres of ``proxy_features`` (each bone's list
  cut once at the default share, ranked on 32 evenly spaced frames of the real training set).
- Score: leave one CMU subject out over the real training frames: ``ProxyAO``'s least-squares fit
  (ridge 1e-5, the occlusion coefficients held <= 0, every frame's mirror pose too) on the other
  four subjects' real frames ("real") or on those and every synthetic frame ("real + synthetic":
  no actor's, so in every fold); mean abs error of clamp(prediction, 0, 1) on the held-out
  subject's real frames, pooled over the five.
- Choice: the lower pooled inner error; within 1e-4: "real" (no extra bake).
- Reported: the pooled error, the walking clips, the hands, per subject, per body part.

The fit and the page are :mod:`.proxy_mix`'s (frames whose label names no subject join every fold).
"""

from __future__ import annotations

from . import proxy_mix

NAME = "synthetic"


def run(train_path, synth_path, log=print) -> dict:
    """Both candidates' inner scores and the choice (JSON-able)."""
    res = proxy_mix.run(train_path, synth_path, log, name=NAME)
    res.pop("upper")
    return res


def markdown(res: dict, command: str) -> str:
    """The report page of :func:`run`'s result."""
    return proxy_mix.markdown(res, command, title="the synthetic library", doc=__doc__, name=NAME, note="")
