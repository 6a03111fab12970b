"""The compiled factored predict equals the operator it factors, for any band layout."""

from __future__ import annotations

import numpy as np
import pytest

from fewbeam.mapping.motion import factored_predict_into


def _reference(bands, dst, src, offset, rotation, belief, prior_entering):
    """out = R·T·belief + prior·entering, R per ring, T from the bands, in plain loops."""
    n_pairs, width, n = bands.shape
    moved = np.zeros_like(belief)
    for p in range(n_pairs):
        for w in range(width):
            for i in range(n):
                j = i + offset[p] + w
                if 0 <= j < n:
                    moved[dst[p], i] += bands[p, w, i] * belief[src[p], j]
    return np.einsum("dsi,si->di", rotation, moved) + prior_entering


@pytest.mark.parametrize("width", [1, 2, 3, 4, 5, 7, 8, 9])
@pytest.mark.parametrize("n_sectors", [1, 2, 3, 4])
def test_factored_predict_matches_reference(width, n_sectors):
    rng = np.random.default_rng(width * 10 + n_sectors)
    n = 41
    pairs = [(d, s) for d in range(n_sectors) for s in range(n_sectors) if abs(d - s) <= 1]
    dst = np.array([d for d, _ in pairs], dtype=np.int64)
    src = np.array([s for _, s in pairs], dtype=np.int64)
    # offsets from far behind to beyond the grid, so that every edge case occurs
    offset = rng.choice([-n - 2, -7, -3, -1, 0, 1, 2, 5, n - 3, n + 1], size=len(pairs))
    bands = rng.random((len(pairs), width, n))
    rotation = rng.random((n_sectors, n_sectors, n))
    belief = rng.random((n_sectors, n))
    prior_entering = rng.random((n_sectors, n))
    scratch = np.empty_like(belief)
    out = np.empty_like(belief)
    factored_predict_into(out, bands, dst, src, offset.astype(np.int64), rotation, belief,
                          prior_entering, scratch)
    want = _reference(bands, dst, src, offset, rotation, belief, prior_entering)
    np.testing.assert_allclose(out, want, rtol=1e-13, atol=1e-15)
