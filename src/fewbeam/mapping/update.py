"""Bayes update of the occupancy belief in log-odds (paper §II-D).

.. math:: \\mathrm{logit}\\, p(c \\mid z) = \\mathrm{logit}\\, p(c)
          + \\ln\\frac{p(z\\mid c=1)}{p(z\\mid c=0)}

The paper writes the update with probabilities; adding log-likelihood ratios to
log-odds is the same rule, and clamping the log-odds keeps every probability
strictly inside (0, 1) whatever the evidence: repeated pings cannot make a cell
certainly empty or certainly occupied, and nothing becomes NaN or infinite.
"""

from __future__ import annotations

import numpy as np

from .. import _kernels

LOG_ODDS_LIMIT = 23.0
"""|log-odds| is clamped here: p ∈ [1.0e-10, 1 − 1.0e-10]."""


def logit(p):
    """ln(p / (1 − p)) of probabilities clamped to the representable range."""
    p = np.clip(p, 1.0 / (1.0 + np.exp(LOG_ODDS_LIMIT)), 1.0 / (1.0 + np.exp(-LOG_ODDS_LIMIT)))
    return np.log(p) - np.log1p(-p)


def bayes_update(belief: np.ndarray, llr: np.ndarray) -> np.ndarray:
    """Posterior occupancy probabilities from prior ``belief`` and per-cell ``llr``.

    >>> p = bayes_update(np.array([0.5, 0.5]), np.array([np.log(9.0), -1e9]))
    >>> p.round(3).tolist()
    [0.9, 0.0]
    >>> bool(p[1] > 0.0)
    True
    """
    if _kernels.AVAILABLE:
        belief = np.ascontiguousarray(belief, dtype=float)
        out = np.empty_like(belief)
        _kernels.bayes_update(belief, np.ascontiguousarray(llr, dtype=float), LOG_ODDS_LIMIT,
                              np.empty_like(belief), out)
        return out
    return bayes_update_numpy(belief, llr)


def bayes_update_numpy(belief: np.ndarray, llr: np.ndarray) -> np.ndarray:
    """The pure-NumPy reference of :func:`bayes_update`."""
    log_odds = np.clip(logit(belief) + llr, -LOG_ODDS_LIMIT, LOG_ODDS_LIMIT)
    return 1.0 / (1.0 + np.exp(-log_odds))
