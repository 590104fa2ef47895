"""The model stage: clustered linear AO (Kirk & Arikan 2006), baselines, evaluation, files.

See :mod:`aomitsuba.model.clustered` for the method and :mod:`aomitsuba.model.blending` for the
exact blending formulas.
"""

from ..character.regions import body_regions
from .baselines import GlobalLinearAO, NearestClusterAO, StaticAO
from .blending import blend_weights
from .clustered import ClusteredAO
from .methods import METHODS, make_estimator
from .proxy import ProxyAO
from .regional import RegionalAO

ESTIMATORS = {c.__name__: c for c in (ClusteredAO, StaticAO, GlobalLinearAO, NearestClusterAO,
                                      RegionalAO, ProxyAO)}

__all__ = ["ClusteredAO", "StaticAO", "GlobalLinearAO", "NearestClusterAO", "RegionalAO", "ProxyAO",
           "blend_weights", "body_regions", "ESTIMATORS", "METHODS", "make_estimator"]
