"""The compiled LLR kernel and its float32 exp/log agree with the NumPy oracles."""

from __future__ import annotations

import os
import subprocess
import sys

import numba
import numpy as np
import pytest

from fewbeam.jit import FASTMATH, exp_f32, exp_nonpositive_f32, log_f32
from fewbeam.mapping.llr import (
    _nearer_max,
    llr_into,
    llr_kernel,
    llr_kernels,
    new_llr_scratch,
    prepare_llr,
)
from fewbeam.mapping.measurement import LLR_LIMIT, MeasurementModel
from fewbeam.scenario import Scenario
from fewbeam.sonar import preset
from fewbeam.world import Pose

FLOAT32_BOUND = 5e-4
"""Largest difference (nats) allowed between the fused layout's float32 pass and float64:
measured up to 2.8e-4 on pings 3–60 m from an obstacle (docs/model.md §8)."""


def _elementwise(fn):
    """A compiled loop applying the float32 helper ``fn`` to every element, compiled as the
    kernels are (their fastmath flags fuse multiply-adds where the processor has them)."""
    def apply(values):
        out = np.empty_like(values)
        for i in range(values.size):
            out[i] = fn(values[i])
        return out
    return numba.njit(fastmath=FASTMATH)(apply)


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


def _beliefs(scenario):
    """The prior, and beliefs from certainly empty to certainly occupied cells."""
    rng = np.random.default_rng(11)
    yield "prior", scenario.grid.initial_belief()
    for k in range(3):          # (each makes the exchange moves try ~64 cells a ping)
        logit = rng.uniform(-23.0, 23.0, scenario.grid.shape)
        yield f"random belief {k}", 1.0 / (1.0 + np.exp(-logit))


def test_llr_fast_matches_numpy(scenario):
    mm = scenario.measurement
    state = prepare_llr(mm, LLR_LIMIT)
    out = np.empty(scenario.grid.shape)
    for label, belief in _beliefs(scenario):
        for name, intensity in _pings(scenario):
            llr_into(out, intensity, belief, *state)
            assert np.isfinite(out).all(), name
            # float32 products (≤ 2.8e-4 nats, docs/model.md §8) and explaining away; at
            # ±200 dB the float64 oracle's own values are multiples of 2^-8 (differences of
            # numbers near 1e13)
            atol = 1e-3 if "200 dB" in name else 5e-4
            np.testing.assert_allclose(out, mm.llr_reference(intensity, belief), rtol=1e-4,
                                       atol=atol, err_msg=f"{label}, {name}")


@pytest.mark.parametrize("n_front", [1, 2, 3, 4, 5, 7, 8, 11, 16, 21, 40])
def test_nearer_max_is_the_largest_heard_value_of_the_nearer_rings(n_front):
    """The body term's window maximum (doubling windows) equals the direct loop over the
    n_front nearer rings that are heard, exactly, rings unheard at the start and scattered."""
    rng = np.random.default_rng(n_front)
    n = 37
    lam = rng.normal(0.0, 50.0, n)
    heard = (rng.random(n) > 0.3).astype(float)
    heard[:3] = 0.0
    out, a, b = np.zeros(n), np.zeros(n), np.zeros(n)
    _nearer_max(lam, heard, n_front, n, out, a, b)
    want = np.full(n, -1e30)
    for i in range(n):
        for j in range(1, n_front + 1):
            if i - j >= 0 and heard[i - j] > 0.5:
                want[i] = max(want[i], lam[i - j])
    np.testing.assert_array_equal(out, want)


def test_exp_f32_matches_numpy():
    exp = _elementwise(exp_f32)
    x = np.concatenate([np.linspace(-80.0, 80.0, 200_001),
                        np.random.default_rng(0).uniform(-80.0, 0.0, 100_000)]).astype(np.float32)
    got = exp(x).astype(np.float64)
    want = np.exp(x.astype(np.float64))
    assert np.max(np.abs(got / want - 1.0)) < 4e-7
    assert exp(np.array([-1e4, 1e4], dtype=np.float32)).tolist() == pytest.approx(
        [np.exp(-80.0), np.exp(80.0)], rel=4e-7)


def test_exp_nonpositive_f32_matches_numpy():
    exp = _elementwise(exp_nonpositive_f32)
    x = np.concatenate([np.linspace(-80.0, 0.0, 200_001),
                        np.random.default_rng(0).uniform(-17.0, 0.0, 100_000)]).astype(np.float32)
    error = np.abs(exp(x).astype(np.float64) / np.exp(x.astype(np.float64)) - 1.0)
    # < 6e-7 with a fused multiply-add; without one (targets without FMA) < 1e-6 from −17
    # and < 5e-6 below, so the bounds here hold either way
    assert np.max(error[x >= -17.0]) < 1e-6
    assert np.max(error) < 5e-6
    assert exp(np.array([-1e4], dtype=np.float32))[0] == pytest.approx(np.exp(-80.0), rel=5e-6)


def test_log_f32_matches_numpy():
    log = _elementwise(log_f32)
    rng = np.random.default_rng(1)
    y = np.concatenate([10.0 ** rng.uniform(-37.0, 38.0, 200_000),
                        1.0 + np.linspace(0.0, 1e-3, 10_000),
                        np.linspace(0.5, 2.0, 100_000)]).astype(np.float32)
    got = log(y).astype(np.float64)
    want = np.log(y.astype(np.float64))
    assert np.max(np.abs(got - want) / np.maximum(1.0, np.abs(want))) < 1e-7


@pytest.mark.parametrize("bearing_points, range_points, cell_multiple, fused", [
    (4, 2, 1, True),        # the default: the fused layout, every point used
    (3, 2, 1, True),        # fused with unused points
    (8, 1, 1, True),        # fused, one range point: both tap groups alike
    (5, 2, 1, False),       # more points than the fused layout holds
    (4, 3, 1, False),
    (4, 2, 2, False),       # cells of two bins: the taps do not advance one bin per ring
])
def test_llr_layouts_match_numpy(bearing_points, range_points, cell_multiple, fused):
    sc = Scenario.build(preset("three"), cell_multiple=cell_multiple)
    mm = MeasurementModel(sc.grid, sc.measurement.estimate,
                          target_strength_db=sc.measurement.target_strength_db,
                          bearing_points=bearing_points, range_points=range_points)
    state = prepare_llr(mm, LLR_LIMIT)
    assert state[0].fused == fused
    blocked = prepare_llr(mm, LLR_LIMIT, fused=False)
    out = np.empty(sc.grid.shape)
    out_blocked = np.empty(sc.grid.shape)
    prior = sc.grid.initial_belief()
    for name, intensity in _pings(sc):
        llr_into(out, intensity, prior, *state)
        assert np.isfinite(out).all(), name
        llr_into(out_blocked, intensity, prior, *blocked)
        if fused:   # float32 products, redone in float64 on loud rings: see FLOAT32_BOUND
            np.testing.assert_allclose(out, out_blocked, rtol=0.0, atol=FLOAT32_BOUND,
                                       err_msg=name)
        else:       # the same layout: identical
            np.testing.assert_array_equal(out, out_blocked, err_msg=name)
        if name.startswith(("ping", "background")):
            # (on the random-dB pings terms of up to 1e20 cancel, and any two summation
            # orders, NumPy's included, differ by up to 0.1 nats there)
            np.testing.assert_allclose(out, mm.llr_reference(intensity), rtol=1e-4,
                                       atol=1e-4, err_msg=name)


@pytest.mark.parametrize("k", [120, 126])     # 126: ring 127 sees it through group 1 only
def test_fused_pass_is_redone_in_float64_where_a_tap_is_loud(k):
    """The cells whose taps read a loud bin are float64; elsewhere the pass is float32.

    Without the float64 redo the cells around this 60 dB echo differ from
    float64 by 2.5e-7 nats (checked; up to 0.2 nats where two loud cells are
    compared); with it their quadrature sums equal the float64 layout's, while
    the quiet cells show the float32 pass's ~1e-7.
    """
    sc = Scenario.build(preset("three"))
    mm = sc.measurement
    fused = prepare_llr(mm, LLR_LIMIT)
    blocked = prepare_llr(mm, LLR_LIMIT, fused=False)
    rng = np.random.default_rng(3)
    intensity = sc.simulator.background * rng.exponential(size=sc.simulator.background.shape)
    intensity[:, k] *= 1e6
    out = np.empty(sc.grid.shape)
    out_blocked = np.empty(sc.grid.shape)
    prior = sc.grid.initial_belief()
    llr_into(out, intensity, prior, *fused)
    llr_into(out_blocked, intensity, prior, *blocked)
    # the rings with a tap on bin k (either range point, either bin of the straddle)
    first = mm.first_bin                                            # (n_rings, n_u)
    hit = np.flatnonzero(((first <= k) & (first + 1 >= k)).any(axis=1))
    assert hit.size
    # the scratch's cells hold each cell's peak and total after the call
    for f, b in zip(fused[1].cells[:2], blocked[1].cells[:2], strict=True):
        np.testing.assert_allclose(f[:, hit], b[:, hit], rtol=1e-12, atol=1e-12)
    assert np.abs(out_blocked[:, hit]).max() > 1.0                   # the echo is evidence there
    far = np.setdiff1d(np.arange(sc.grid.shape[1]), np.arange(hit.min() - 40, hit.max() + 40))
    quiet = np.abs(out[:, far] - out_blocked[:, far])
    assert 0.0 < quiet.max() < FLOAT32_BOUND                         # the float32 pass is in use


def test_fused_layout_refused_where_it_does_not_fit():
    sc = Scenario.build(preset("three"), cell_multiple=2)
    with pytest.raises(ValueError, match="fused layout"):
        prepare_llr(sc.measurement, LLR_LIMIT, fused=True)


def test_llr_scratch_copies_are_independent():
    """Two users of one model's layouts share the constants and nothing they write."""
    sc = Scenario.build(preset("three"))
    first = sc.measurement.layout()
    second = sc.measurement.layout()
    for a, b in zip(first[1], second[1], strict=True):
        assert not np.shares_memory(a, b)
    assert first[0] is second[0]                         # the layout is built once
    # fresh scratch is zero: the padding of the intensity rows must read as zero
    assert not any(np.any(a) for a in second[1])
    pings = [intensity for _, intensity in _pings(sc)][:2]
    prior = sc.grid.initial_belief()
    alone = np.empty(sc.grid.shape)
    llr_into(alone, pings[0], prior, *first)
    llr_into(np.empty(sc.grid.shape), pings[1], prior, *second)
    again = np.empty(sc.grid.shape)
    llr_into(again, pings[0], prior, *first)
    np.testing.assert_array_equal(alone, again)


_CHECKED_RUN = """
import dataclasses, sys
import numba, numpy as np
from fewbeam.mapping.llr import llr_into, llr_kernel, new_llr_scratch, prepare_llr
from fewbeam.mapping.measurement import LLR_LIMIT, MeasurementModel
from fewbeam.scenario import Scenario
from fewbeam.sonar import preset

@numba.njit
def past_the_end(a):
    return a[a.size]
try:
    past_the_end(np.zeros(3))
    sys.exit("bounds checks are off: NUMBA_BOUNDSCHECK had no effect")
except IndexError:
    pass
name, changes, points = sys.argv[1], eval(sys.argv[2]), eval(sys.argv[3])
sc = Scenario.build(dataclasses.replace(preset(name), **changes))
mm = MeasurementModel(sc.grid, sc.measurement.estimate,
                      target_strength_db=sc.measurement.target_strength_db,
                      bearing_points=points[0], range_points=points[1])
rng = np.random.default_rng(7)
sim = sc.simulator
pings = [sim.ping(sc.world.start._replace(x_m=float(k)), sc.obstacles(k), rng).intensity
         for k in range(3)]
loud_ends = pings[0].copy()                  # the float64 redo at the first and last rings
loud_ends[:, [0, 1, -2, -1]] *= 1e8
pings += [loud_ends, np.full_like(loud_ends, 1e20)]
out = np.empty(sc.grid.shape)
for fused in (True, False):
    layout, scratch = prepare_llr(mm, LLR_LIMIT, fused=fused)
    for intensity in pings:
        llr_into(out, intensity, sc.grid.initial_belief(), layout, scratch)
"""


@pytest.mark.compile_heavy
@pytest.mark.parametrize("name, sonar_changes, points", [
    ("single", {}, (4, 2)),
    ("single", {"min_range_m": 20.0}, (4, 2)),       # many rings before the first bin
    ("three", {"min_range_m": 20.0}, (4, 2)),
    ("three", {}, (2, 1)),
    ("three-fan", {}, (4, 2)),
])
def test_llr_reads_and_writes_only_its_own_arrays(tmp_path_factory, name, sonar_changes, points):
    """Compiled with bounds checks everywhere (NUMBA_BOUNDSCHECK=1, in a process of its own
    with a cache of its own), the kernel raises nothing, in either layout.

    A read past a scratch row is multiplied by a zero weight, which hides it
    unless the memory beyond holds a NaN; bounds checks find it every time.
    The child first checks that bounds checks are on (~15 s to compile).
    """
    cache = tmp_path_factory.getbasetemp() / "boundscheck-cache"
    env = dict(os.environ, NUMBA_BOUNDSCHECK="1", NUMBA_CACHE_DIR=str(cache))
    done = subprocess.run([sys.executable, "-c", _CHECKED_RUN, name, repr(sonar_changes),
                           repr(points)], env=env, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-3000:]


@pytest.mark.parametrize("options", [dict(), dict(explanation="pairwise"),
                                     dict(bearing_points=16),
                                     dict(bearing_points=16, explanation="pairwise")])
def test_the_kernel_of_a_layouts_kind_is_llr_into(options):
    """llr_kernels gives, for each of the four kinds of layout (fused or blocked, joint or
    pairwise), the two halves compiled for that kind alone (what the episode loop calls): the
    same LLR as llr_into, to the bit, and a different cell stage (llr_kernel) for each kind."""
    sc = Scenario.build(preset("three"))
    mm = sc.measurement.variant(**options)
    layout, scratch = mm.layout()
    assert (bool(layout.fused), bool(layout.joint)) == ("bearing_points" not in options,
                                                        "explanation" not in options)
    out = np.zeros(sc.grid.shape)
    stage, explain = llr_kernels(out, np.zeros(sc.simulator.background.shape),
                                 out, layout, scratch)
    assert stage.dispatcher is llr_kernel(layout) and stage.dispatcher is not llr_into
    assert len({llr_kernel(sc.measurement.variant(**o).layout()[0]) for o in
                (dict(), dict(explanation="pairwise"), dict(bearing_points=16))}) == 3
    rng = np.random.default_rng(11)
    belief = 1.0 / (1.0 + np.exp(-rng.uniform(-23.0, 23.0, sc.grid.shape)))
    for k in range(3):
        pose = Pose(float(rng.uniform(0, 60)), float(rng.uniform(20, 80)), 0.0)
        intensity = sc.simulator.ping(pose, sc.obstacles(k), rng).intensity
        out, ref = np.zeros(sc.grid.shape), np.zeros(sc.grid.shape)
        stage(out, intensity, belief, layout, scratch, explain)
        llr_into(ref, intensity, belief, layout, new_llr_scratch(scratch))
        np.testing.assert_array_equal(out, ref)
        assert np.abs(ref).max() > 1.0           # (a ping with evidence: the test has teeth)
