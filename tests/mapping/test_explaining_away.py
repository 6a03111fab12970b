"""The measurement model's properties (docs/model.md §4.2), not only its equations.

* pairwise explanation: explained evidence is discounted towards zero, never below it;
* both explanations: a map driven to the floor recovers a new obstacle in one ping, and
  behind a face heard in a nearer ring a quiet ping counts at most ln η;
* η, the body probability, is what a Monte Carlo of discs and cells gives.

The joint explanation's own properties are in ``test_joint_explanation.py``.
"""

from __future__ import annotations

import numpy as np
import pytest

from fewbeam.mapping.measurement import EXPLANATIONS, LLR_LIMIT, body_probability
from fewbeam.scenario import Scenario
from fewbeam.sonar import preset
from fewbeam.world import Obstacles, Pose


@pytest.fixture(scope="module", params=["single", "three", "three-fan"])
def scenario(request):
    return Scenario.build(preset(request.param))


def explained(mm, explanation):
    """``mm`` with the given explanation (the scenario's model is the default, joint)."""
    if mm.explanation == explanation:
        return mm
    return mm.variant(explanation=explanation)


def _pings(scenario, n=12):
    sim = scenario.simulator
    rng = np.random.default_rng(5)
    for k in range(n):
        pose = Pose(float(rng.uniform(0, 60)), float(rng.uniform(20, 80)),
                    float(rng.uniform(-0.5, 0.5)))
        yield sim.ping(pose, scenario.obstacles(k), rng).intensity


def _beliefs(scenario):
    rng = np.random.default_rng(9)
    shape = scenario.grid.shape
    yield scenario.grid.initial_belief()
    yield np.full(shape, 1.0 - 1e-10)                       # every neighbour believed
    yield 1.0 / (1.0 + np.exp(-rng.uniform(-23.0, 23.0, shape)))


def test_explained_evidence_lies_between_zero_and_the_cells_own(scenario):
    mm = explained(scenario.measurement, "pairwise")
    informative = mm.informative
    for intensity in _pings(scenario):
        own = mm.own_evidence(intensity)[:mm.n_mapped]
        for belief in _beliefs(scenario):
            llr = mm.llr_from_intensity(intensity, belief)
            positive = (own >= 0.0) & informative
            assert np.all(llr[positive] >= -1e-4)
            assert np.all(llr[positive] <= np.minimum(own[positive], LLR_LIMIT) + 1e-4)
            negative = (own < 0.0) & informative                  # never explained away
            np.testing.assert_allclose(llr[negative], np.maximum(own[negative], -LLR_LIMIT),
                                       atol=1e-4)


@pytest.mark.parametrize("explanation", EXPLANATIONS)
@pytest.mark.parametrize("name, half_width_deg", [
    ("single", 8.0), ("three", 8.0), ("three-fan", 25.0),
])
def test_a_map_at_the_floor_recovers_a_new_obstacle_in_one_ping(name, half_width_deg,
                                                                 explanation):
    """Cells a lagging map drove to the floor (p = 1e-10) explain almost nothing, so the
    cell that best explains a new obstacle's echo gains ≥ 23 nats: above p = 0.5 at once.

    (Not for ``three``'s side sectors: a conical side beam cannot tell 14° from 22°, and
    the guard, at the prior's odds, then takes the echo; docs/model.md §4.2.)
    """
    sc = Scenario.build(preset(name))
    mm = explained(sc.measurement, explanation)
    floor = np.full(sc.grid.shape, 1e-10)
    rng = np.random.default_rng(1)
    for _ in range(20):
        r, b = rng.uniform(10.0, 45.0), np.radians(rng.uniform(-half_width_deg, half_width_deg))
        obstacle = Obstacles([r * np.cos(b)], [r * np.sin(b)], 2.0, -30.0)
        intensity = sc.simulator.ping(Pose(0.0, 0.0, 0.0), obstacle, rng).intensity
        assert mm.llr_from_intensity(intensity, floor).max() >= 23.0


@pytest.mark.parametrize("explanation", EXPLANATIONS)
def test_a_quiet_ping_behind_a_heard_face_counts_at_most_ln_eta(explanation):
    sc = Scenario.build(preset("three"))
    mm = explained(sc.measurement, explanation)
    intensity = np.full(sc.simulator.background.shape, 1e-20)    # silence: every cell quiet
    face_ring = 80
    bins = mm.first_bin[face_ring]
    intensity[:, bins.min():bins.max() + 2] = 1e20                # a loud face at ring 80
    llr = mm.llr_from_intensity(intensity)
    body = np.exp(mm.log_body[:mm.n_mapped])
    behind = slice(face_ring + 2, face_ring + mm.n_front)
    assert np.all(llr[:, behind] >= np.log(body[:, behind]) - 1e-3)
    # beyond the obstacle's depth, and in front of the face, silence is strong evidence
    beyond = slice(face_ring + mm.n_front + 3, face_ring + mm.n_front + 40)
    assert np.all(llr[:, beyond] < np.log(body[:, beyond]) - 5.0)
    in_front = slice(face_ring - 40, face_ring - 3)
    assert np.all(llr[:, in_front] < np.log(body[:, in_front]) - 5.0)


def _body_monte_carlo(length, width, radius, rng, n=200_000):
    """P(a disc covering a length × width rectangle holds none of its facing half-circle)."""
    cx = rng.uniform(-radius, length + radius, n)
    cy = rng.uniform(-radius, width + radius, n)
    gap = np.hypot(np.maximum(np.maximum(-cx, cx - length), 0.0),
                   np.maximum(np.maximum(-cy, cy - width), 0.0))
    cover = gap <= radius
    cx, cy = cx[cover], cy[cover]
    facing = rng.uniform(0.0, 2.0 * np.pi, cx.size)[:, None]
    t = facing + np.linspace(-np.pi / 2, np.pi / 2, 200)[None, :]
    px, py = cx[:, None] + radius * np.cos(t), cy[:, None] + radius * np.sin(t)
    face = ((px >= 0) & (px <= length) & (py >= 0) & (py <= width)).any(axis=1)
    return 1.0 - face.mean()


@pytest.mark.parametrize("length, width, radius", [
    (0.373, 1.0, 2.0),          # a cell near the vehicle, narrow next to the obstacle
    (0.373, 2.0, 2.0),
    (1.0, 1.0, 1.0),
])
def test_body_probability_matches_a_monte_carlo_where_cells_are_small(length, width, radius):
    """Where cells are no wider than the obstacle the Minkowski formula holds to 0.03.

    (Wider cells are where it is approximate: the half-circle's extent across a
    wide cell is ~1.6a, not the 2a of its mean projected length; docs/model.md §4.2.)
    """
    eta = body_probability([width], [1.0], length, radius)[0, 0]
    assert eta == pytest.approx(_body_monte_carlo(length, width, radius,
                                                  np.random.default_rng(0)), abs=0.03)
