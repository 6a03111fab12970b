"""The fast LLR kernel and its float32 exp/log agree with the NumPy references.

Skipped where numba is not installed (or FEWBEAM_PURE_NUMPY is set).
"""

from __future__ import annotations

import numpy as np
import pytest

from fewbeam import _kernels
from fewbeam.episode import Scenario
from fewbeam.mapping.measurement import LLR_LIMIT
from fewbeam.sonar import preset
from fewbeam.world import Pose

pytestmark = pytest.mark.skipif(not _kernels.AVAILABLE, reason="numba kernels not in use")


def _elementwise(fn):
    """A compiled loop applying the float32 helper ``fn`` to every element."""
    def apply(values):
        out = np.empty_like(values)
        for i in range(values.size):
            out[i] = fn(values[i])
        return out
    return _kernels.numba.njit(apply)


@pytest.fixture(scope="module", params=["single", "three", "three-fan"])
def scenario(request):
    return Scenario.build(preset(request.param))


def _pings(scenario):
    """Typical pings (obstacles near and far, all headings), background only, and extremes."""
    sim = scenario.simulator
    shape = sim.background.shape
    rng = np.random.default_rng(7)
    for k in range(25):
        pose = Pose(float(rng.uniform(0, 80)), float(rng.uniform(10, 90)),
                    float(rng.uniform(-np.pi, np.pi)))
        yield f"ping {k}", sim.ping(pose, scenario.obstacles(k), rng).intensity
    for k in range(3):
        yield f"background {k}", sim.background * rng.exponential(size=shape)
    for level in (-200.0, 200.0):
        yield f"{level} dB", np.full(shape, 10.0 ** (level / 10.0))
    for k in range(5):
        yield f"±200 dB mix {k}", np.where(rng.random(shape) < 0.5, 1e20, 1e-20)
        yield f"random dB {k}", 10.0 ** rng.uniform(-20.0, 20.0, shape)


def test_llr_fast_matches_numpy(scenario):
    mm = scenario.measurement
    state = _kernels.prepare_llr(mm, LLR_LIMIT)
    out = np.empty(scenario.grid.shape)
    for name, intensity in _pings(scenario):
        _kernels.log_likelihood_ratio(intensity, out, *state)
        assert np.isfinite(out).all(), name
        np.testing.assert_allclose(out, mm.llr_from_intensity_numpy(intensity), rtol=1e-4,
                                   atol=1e-4, err_msg=name)


def test_exp_f32_matches_numpy():
    exp = _elementwise(_kernels.exp_f32)
    x = np.concatenate([np.linspace(-80.0, 80.0, 200_001),
                        np.random.default_rng(0).uniform(-80.0, 0.0, 100_000)]).astype(np.float32)
    got = exp(x).astype(np.float64)
    want = np.exp(x.astype(np.float64))
    assert np.max(np.abs(got / want - 1.0)) < 2e-7
    assert exp(np.array([-1e4, 1e4], dtype=np.float32)).tolist() == pytest.approx(
        [np.exp(-80.0), np.exp(80.0)], rel=2e-7)


def test_log_f32_matches_numpy():
    log = _elementwise(_kernels.log_f32)
    rng = np.random.default_rng(1)
    y = np.concatenate([10.0 ** rng.uniform(-37.0, 38.0, 200_000),
                        1.0 + np.linspace(0.0, 1e-3, 10_000),
                        np.linspace(0.5, 2.0, 100_000)]).astype(np.float32)
    got = log(y).astype(np.float64)
    want = np.log(y.astype(np.float64))
    assert np.max(np.abs(got - want) / np.maximum(1.0, np.abs(want))) < 1e-7
