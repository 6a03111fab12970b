"""The detection model (paper §II): a beam-matched polar occupancy grid.

``grid``         the polar grid of beam-matched cells and its construction from a sonar;
``measurement``  per-cell log-likelihood ratios of a ping;
``motion``       the transition operator that propagates belief between pings;
``update``       the Bayes update in log-odds;
``coverage``     the belief's coverage marginal: obstacles' bodies behind believed faces and
                 across sector edges.
"""

from .grid import DEFAULT_PRIOR, PolarGrid, grid_for_sonar, sectors_from_cutoffs
from .measurement import MeasurementModel
from .update import LOG_ODDS_LIMIT, bayes_update, logit

__all__ = [
    "DEFAULT_PRIOR",
    "LOG_ODDS_LIMIT",
    "MeasurementModel",
    "PolarGrid",
    "bayes_update",
    "grid_for_sonar",
    "logit",
    "sectors_from_cutoffs",
]
