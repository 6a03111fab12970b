"""The joint explanation of a ping (docs/model.md §4.2): properties, and the compiled kernel
against its NumPy oracle.

* the compiled LLR equals ``llr_reference`` on real pings and beliefs, and the oracle's set
  of obstacles (``explanation_set``) is the kernel's;
* a ping of one point echo: the cell that made it keeps its whole evidence, as if alone;
* one point echo in a side sector of ``three-fan``: the centre cells of its range get no
  positive evidence (the pairwise approximation floors their evidence at zero: it cannot
  refute them);
* two side echoes at one range: the exchange move takes out the centre point the greedy
  search chose first;
* the same with the centre beam silent: the first growth, among the cells each one's loudest
  beam argues for, explains them by the side cells, and the centre point is never chosen;
* that first growth's choice (``direct_support``, the oracle's; the kernel's is checked
  through the LLRs above) reads the beam aimed into the cell's sector, and that beam only;
* where no echo is heard, both explanations agree;
* believed cells behind a loud face join the explanation as its body and add no echo.
"""

from __future__ import annotations

import numpy as np
import pytest

from fewbeam.mapping.llr import NEIGHBOUR_RINGS, llr_into
from fewbeam.scenario import Scenario
from fewbeam.sonar import preset
from fewbeam.world import Pose


@pytest.fixture(scope="module", params=["single", "three", "three-fan"])
def scenario(request):
    return Scenario.build(preset(request.param))


def pairwise(mm):
    return mm.variant(explanation="pairwise")


def point_echo(mm, sector, ring, point=0):
    """Mean intensity of background plus the model's own hypothesis: one point of cell
    (sector, ring), quadrature point ``point`` (bearing-major), through every beam."""
    n_sectors, n_p, n_u = mm.quadrature_shape
    g = mm.g.reshape(n_sectors, n_p * n_u, *mm.g.shape[1:])
    snr = g[sector, point, :, ring] / (1.0 - g[sector, point, :, ring])
    extra = np.zeros(mm.inv_background.size)
    np.add.at(extra, mm.gather[point % n_u, :, ring], snr)
    return extra.reshape(mm.inv_background.shape)


def two_side_echoes(mm, ring):
    """One point echo in each side sector of a three-sector fan at ring
    ``ring``, at the bearing nearest the centre, peaking at SNR 1.2e3 (starboard) and 1e3
    (port): not a mirror image, so that no two cells tie.  The echoes' SNR per (beam,
    bin): the intensity is the background times one plus it."""
    n_p = mm.quadrature_shape[1]
    starboard = point_echo(mm, 0, ring, point=(n_p - 1) * 2)
    port = point_echo(mm, 2, ring, point=0)
    return 1.2e3 * starboard / starboard.max() + 1e3 * port / port.max()


def test_the_kernel_matches_its_oracle(scenario):
    mm = scenario.measurement
    assert mm.explanation == "joint"
    rng = np.random.default_rng(3)
    beliefs = [scenario.grid.initial_belief(), np.full(scenario.grid.shape, 1e-10),
               1.0 / (1.0 + np.exp(-rng.uniform(-23.0, 23.0, scenario.grid.shape)))]
    for k in range(6):
        pose = Pose(float(rng.uniform(0, 60)), float(rng.uniform(20, 80)),
                    float(rng.uniform(-0.5, 0.5)))
        intensity = scenario.simulator.ping(pose, scenario.obstacles(k), rng).intensity
        for belief in beliefs:
            np.testing.assert_allclose(mm.llr_from_intensity(intensity, belief),
                                       mm.llr_reference(intensity, belief),
                                       rtol=1e-4, atol=1e-3)


def test_the_oracles_set_is_the_kernels(scenario):
    """``explanation_set`` (the NumPy oracle's S, which diagnostics read) holds the cells the
    compiled kernel's final set holds, in the same order, on real pings; a lone point echo's
    set holds its own cell, and the pairwise approximation has no set."""
    mm = scenario.measurement
    rng = np.random.default_rng(7)
    layout, scratch = mm.layout()
    llr = np.empty(scenario.grid.shape)
    belief = scenario.grid.initial_belief()
    sizes = []
    for k in range(4):
        pose = Pose(float(rng.uniform(0, 60)), float(rng.uniform(20, 80)),
                    float(rng.uniform(-0.5, 0.5)))
        intensity = scenario.simulator.ping(pose, scenario.obstacles(k), rng).intensity
        scratch.jpick[:] = -2
        llr_into(llr, intensity, belief, layout, scratch)
        kernel = [(int(s), int(n)) for s, n in scratch.jpick.T if s >= 0]
        assert mm.explanation_set(intensity, belief) == kernel
        sizes.append(len(kernel))
    assert max(sizes) > 0
    background = 1.0 / mm.inv_background
    intensity = background * (1.0 + 1e4 * point_echo(mm, 0, 80))
    assert (0, 80) in mm.explanation_set(intensity)
    with pytest.raises(ValueError, match="no set"):
        pairwise(mm).explanation_set(intensity)


@pytest.mark.parametrize("options", [dict(bearing_points=16),               # blocked layout
                                     dict(bearing_points=3, range_points=1)])  # fused, U = 1
def test_the_kernel_matches_its_oracle_on_other_quadratures(options):
    """The re-evaluation's ring-major tables hold for any quadrature size and either layout."""
    sc = Scenario.build(preset("three-fan"))
    mm = sc.measurement.variant(**options)
    rng = np.random.default_rng(5)
    belief = 1.0 / (1.0 + np.exp(-rng.uniform(-23.0, 23.0, sc.grid.shape)))
    for k in range(3):
        pose = Pose(float(rng.uniform(0, 60)), float(rng.uniform(20, 80)),
                    float(rng.uniform(-0.5, 0.5)))
        intensity = sc.simulator.ping(pose, sc.obstacles(k), rng).intensity
        for prior in (sc.grid.initial_belief(), belief):
            np.testing.assert_allclose(mm.llr_from_intensity(intensity, prior),
                                       mm.llr_reference(intensity, prior),
                                       rtol=1e-4, atol=1e-3)


def test_one_echo_keeps_its_whole_evidence(scenario):
    mm = scenario.measurement
    background = 1.0 / mm.inv_background
    for ring in (60, 120):
        intensity = background * (1.0 + 1e4 * point_echo(mm, 0, ring))
        llr = mm.llr_from_intensity(intensity)
        own = mm.own_evidence(intensity)[:mm.n_mapped]
        best = np.unravel_index(int(np.argmax(llr)), llr.shape)
        assert llr[best] == pytest.approx(min(own[best], 50.0), abs=1e-3)
        assert llr[best] > 23.0


def test_a_side_echo_gives_the_centre_no_positive_evidence():
    """One point echo in a side sector of ``three-fan``: the centre sector's cells of that
    range, which hear it through the centre beam's skirt and the side beam's overlap, are
    explained by it and gain nothing; the side cell gains.  (The pairwise approximation
    can only floor the centre's evidence at zero.)"""
    sc = Scenario.build(preset("three-fan"))
    mm = sc.measurement
    background = 1.0 / mm.inv_background
    centre = 1
    n_p = mm.quadrature_shape[1]
    for sector, point in ((0, (n_p - 1) * 2), (2, 0)):       # the bearing nearest the centre
        for ring in (60, 90, 120):
            echo = point_echo(mm, sector, ring, point=point)
            intensity = background * (1.0 + 1e3 * echo / echo.max())
            # at its prior, as its neighbours are (a cell set below theirs would leave the
            # straddled echo to the neighbouring ring), or believed
            for p in (sc.grid.prior_cells[sector, ring], 0.5):
                belief = sc.grid.initial_belief().copy()
                belief[sector, ring] = p
                joint = mm.llr_from_intensity(intensity, belief)
                assert joint[sector, ring] > 5.0
                assert np.all(joint[centre, ring - 1:ring + 2] <= 1e-3)
            floored = pairwise(mm).llr_from_intensity(intensity, belief)
            assert np.all(floored[centre, ring - 1:ring + 2] >= -1e-4)


@pytest.mark.parametrize("ring", [90, 120])
def test_two_side_echoes_at_one_range_are_not_left_to_a_centre_point(ring):
    """Two point echoes at one range, one in each side sector of ``three-fan``, at the
    bearings nearest the centre: one centre point explains both better than either side
    point, so the greedy search chooses it first and the side cells, explained by it, gained
    2.5 and 9.8 nats (the centre 50).  The exchange move takes it out, the set grown again
    without it holds both side cells, and its log posterior odds is higher: the side cells
    get their whole evidence, the centre next to none."""
    sc = Scenario.build(preset("three-fan"))
    mm = sc.measurement
    intensity = (1.0 + two_side_echoes(mm, ring)) / mm.inv_background
    layout, scratch = mm.layout()
    scratch.jpick[:] = -2
    llr = np.empty(sc.grid.shape)
    llr_into(llr, intensity, sc.grid.initial_belief(), layout, scratch)
    assert (scratch.jpick[0, 0], scratch.jpick[1, 0]) == (-1, ring)   # chosen first, left out
    assert llr[0, ring] > 23.0 and llr[2, ring] > 23.0
    assert np.all(llr[1, ring - 1:ring + 2] < 5.0)              # (greedy alone: 50, the clip)
    np.testing.assert_allclose(llr, mm.llr_reference(intensity, sc.grid.initial_belief()),
                               rtol=1e-4, atol=1e-3)


@pytest.mark.parametrize("ring", [20, 40, 60, 90, 120])
def test_two_side_echoes_with_the_centre_beam_silent_are_the_side_cells(ring):
    """Two point echoes at one range, one in each side sector of ``three-fan`` at the bearing
    nearest the centre, and nothing in the centre beam: the faces of two obstacles, one on
    either side.  A centre point explains both side beams at once and pays for the silent
    centre beam as a fade; the greedy search over every cell chose it first and, out to
    26 m, kept it against the exchange move (LLR 50 there, the side cells at most zero).  Its
    own loudest beam, the centre's, argues against it, so the first growth never offers it:
    the side cells explain their beams and the centre is refuted."""
    sc = Scenario.build(preset("three-fan"))
    mm = sc.measurement
    extra = two_side_echoes(mm, ring)
    extra[1] = 0.0                                              # the centre beam hears nothing
    intensity = (1.0 + extra) / mm.inv_background
    belief = sc.grid.initial_belief()
    layout, scratch = mm.layout()
    scratch.jpick[:] = -2
    llr = np.empty(sc.grid.shape)
    llr_into(llr, intensity, belief, layout, scratch)
    near = slice(ring - 1, ring + 2)
    assert llr[0, near].max() > 23.0 and llr[2, near].max() > 23.0
    assert np.all(llr[1, near] < 0.0)
    final = [int(n) for s, n in scratch.jpick.T if s == 1]     # (left out or rejected: −1)
    assert not any(abs(n - ring) <= 1 for n in final)           # not in the final set
    np.testing.assert_allclose(llr, mm.llr_reference(intensity, belief), rtol=1e-4, atol=1e-3)


def test_direct_support_reads_the_beam_aimed_into_the_sector(scenario):
    """The model's own point echo of a mapped cell supports it; with the row of the beam
    aimed into its sector set to the background, the others kept, it does not, and with any
    other beam's row so set (one that hears the echo too, through its skirt) it still does."""
    mm = scenario.measurement
    sonar = scenario.simulator.sonar
    background = 1.0 / mm.inv_background
    edges = scenario.grid.sector_edges_rad
    for sector in range(mm.n_mapped):
        aimed = [b for b, beam in enumerate(sonar.beams)
                 if edges[sector, 0] <= beam.azimuth_rad <= edges[sector, 1]]
        assert len(aimed) == 1
        for ring in (40, 100):
            intensity = background * (1.0 + point_echo(mm, sector, ring, point=2))
            assert mm.direct_support(intensity)[sector, ring]
            for b in range(len(sonar.beams)):
                silent = intensity.copy()
                silent[b] = background[b]
                assert mm.direct_support(silent)[sector, ring] == (b != aimed[0])


def test_where_nothing_is_heard_both_explanations_agree(scenario):
    """Away from every cell more likely present than absent (none joins the explanation),
    the joint explanation changes nothing."""
    mm = scenario.measurement
    rng = np.random.default_rng(11)
    background = 1.0 / mm.inv_background
    intensity = background * rng.exponential(size=background.shape)   # background only
    belief = scenario.grid.initial_belief()
    own = mm.own_evidence(intensity)
    odds = np.vstack([np.log(belief / (1.0 - belief)), mm.guard_log_odds])  # each cell's prior
    candidate = np.flatnonzero(((own + odds) > 0.0).any(axis=0))
    far = np.ones(scenario.grid.n_rings, dtype=bool)
    for ring in candidate:
        far[max(ring - NEIGHBOUR_RINGS - 1, 0):ring + NEIGHBOUR_RINGS + 2] = False
    assert far.sum() > scenario.grid.n_rings // 2
    joint = mm.llr_from_intensity(intensity, belief)
    other = pairwise(mm).llr_from_intensity(intensity, belief)
    quiet = (own[:mm.n_mapped] < 0.0) & far[None, :]
    np.testing.assert_allclose(joint[quiet], other[quiet], atol=1e-3)


def test_a_variant_keeps_every_other_option(scenario):
    mm = scenario.measurement
    other = mm.variant(explanation="pairwise")
    assert other.explanation == "pairwise" and mm.explanation == "joint"
    assert other.quadrature_shape == mm.quadrature_shape
    np.testing.assert_array_equal(other.g, mm.g)
    np.testing.assert_array_equal(other.log_body, mm.log_body)
    assert mm.variant(bearing_points=8).quadrature_shape[1] == 8


def test_a_believed_body_adds_no_echo(scenario):
    """The cells behind a loud face that the map believes occupied join the explanation as
    the face's body, not as echoes of their own: the echo a chosen cell adds is its face's
    times the face's share of its presence (before, each added a full point echo, SNR ~10⁴,
    that no bin held)."""
    mm = scenario.measurement
    background = 1.0 / mm.inv_background
    ring = 100
    intensity = background * (1.0 + 1e4 * point_echo(mm, 0, ring))
    behind = range(ring + NEIGHBOUR_RINGS + 1, ring + mm.n_front)
    believed = scenario.grid.initial_belief().copy()
    believed[0, behind.start:behind.stop] = 1.0 - 1e-6
    layout, scratch = mm.layout()
    scratch.jpick[:] = -1
    llr = np.empty(scenario.grid.shape)
    llr_into(llr, intensity, believed, layout, scratch)
    picks = {(int(s), int(n)): scratch.jw[k].sum() for k, (s, n) in enumerate(scratch.jpick.T)
             if s >= 0}
    assert picks[0, ring] == pytest.approx(1.0, abs=1e-6)         # the face: its whole echo
    for n in behind:                                                # the body: chosen, silent
        assert picks[0, n] < 0.01                                   # (a full echo: 1)
        assert llr[0, n] > -3.5                                     # at most ln η against
    np.testing.assert_allclose(llr, mm.llr_reference(intensity, believed), rtol=1e-4, atol=1e-3)
