"""The compiled log-likelihood ratio of one ping: the measurement update's kernel.

Computes, per cell, the quantity that
:meth:`fewbeam.mapping.measurement.MeasurementModel.llr_reference` computes in
NumPy (quadrature log-likelihood ratios, log-sum-exp over the quadrature,
explaining away across rings i−1..i+1, clamp, informative mask), several times
faster than a straightforward compiled loop over the same layout.  The layout
(:class:`LLRLayout`) is built once per measurement model by
:func:`prepare_llr`; every user has its own :class:`LLRScratch`.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..jit import (
    FASTMATH,
    Kernel,
    copy_into,
    exp_f32,
    exp_nonpositive_f32,
    helper,
    inline,
    jit,
    log_f32,
)

# --------------------------------------------------------------------------- measurement
# Fast compiled per-cell LLR of one ping, for fusing into bigger compiled loops.
#
# Computes the same quantity as
# :meth:`fewbeam.mapping.measurement.MeasurementModel.llr_reference`
# (quadrature log-likelihood ratios, log-sum-exp over the quadrature, explaining
# away across rings i−1..i+1, clamp, informative mask) several times faster
# than a straightforward compiled loop over the same layout:
#
# * layouts built once by :func:`prepare_llr`, padded so that every inner loop runs
#   along contiguous rings with no remainder;
# * for the usual quadrature (≤ 8 points per cell, ≤ 6 taps per point) and
#   cells whose bins advance one per ring, the "fused" layout: one float32 pass
#   per sector computes each cell's eight ℓ, their maximum and their
#   exponentials in registers (:func:`_cells_fused`); the blocks of 16 rings
#   where a tap is loud (:data:`LOUD`) are then redone in float64
#   (:func:`_cells_fused_exact`); other layouts take the float64 blocked passes
#   (:func:`_cells_blocked`) through scratch arrays;
# * branch-free float32 ``exp`` and ``log`` (:func:`exp_f32`,
#   :func:`exp_nonpositive_f32`, :func:`log_f32`) that the compiler inlines and
#   vectorizes, where the library calls stay scalar;
# * the explaining away from per-ring maxima and sums, each cell's own ring summed
#   over the other sectors directly (no "window less self" cancellation), with
#   float32 exponentials of non-positive arguments;
# * the joint explanation (:func:`_explain_jointly`) evaluates the window of rings
#   about each chosen cell again, given the chosen echoes (:func:`_lambda_given`,
#   ~35 windows per three-beam ping).  Its tap table is by ring, tap, range point,
#   bearing point and sector (``rsnr``), so that the taps of one range point read
#   one bin at every bearing and in every sector: a bin's 1/(1 + e) and x/(1 + e)
#   are taken once and laid out beside the taps, the window's taps are one flat
#   float64 pass, and the log-sum-exp over each cell's points runs along the
#   window's cells, in rows of one point padded to :data:`_CELL_LANES` (along a
#   cell's 8 points the loops are too short for the vector units).  Each value is
#   computed by the same operations in the same order as in the per-point loops
#   this layout replaced, so the LLRs are the same to the bit;
# * LLVM vectorizes a loop only if the run-time checks that its arrays do not
#   overlap stay within budget (numba cannot mark arrays ``noalias``); the
#   fused pass reads 68 rows, so the budget is raised (:data:`ALIAS_CHECKS`), and
#   ``error_model="numpy"`` keeps divisions free of branches.
#
# Precision.  In the fused layout's float32 pass each ℓ is taken less the
# cell's largest constant (added back in float64), so that its float32 sums stay
# of the size of Σ g·x; below :data:`LOUD` that keeps it within 2.8e-4 nats of
# float64 (median 6e-8), and above it the rings are redone in float64.  The
# blocked layouts accumulate in float64 throughout.  Every exponential is of an
# argument clamped to ±80, where the reference would underflow to zero or
# overflow; that changes only values whose magnitude is beyond ~75 and which
# the ±``LLR_LIMIT`` clamp (50) maps to the same output.

_ROWS = 4
"""Rows (sector × bearing point) per block of the blocked product; the block is written out."""

_TAPS = 3
"""Taps (beam × bin) per pass of the blocked product; the pass is written out."""

_LANES = 8
"""Ring padding of the blocked layout (the fused one pads to :data:`_EXACT_BLOCK`)."""

_EXACT_BLOCK = 16
"""Rings per block of the fused layout's float64 redo (the ring padding of that layout):
the compiler's vector loop is not entered below about 16 iterations."""

_FUSED_POINTS = 8
"""Quadrature points per cell in the fused layout, in two groups of four with one tap set
each: bearing points × range points up to 4 × 2, or up to 8 × 1."""

_FUSED_TAPS = 6
"""Taps (beam × bin) per quadrature point in the fused layout: three beams of two bins."""

_PAD_LOG = -1e30
"""ℓ of an unused point of the fused layout: its e^{ℓ − peak} is e^{−80} ≈ 2e-35 (the
exponential's clamp), which a total of at least 1 does not resolve in float64."""
LOUD = 1000.0
"""x = z/B (30 dB above the mean background) from which a block of rings is redone in float64.

The float32 pass rounds sums of products up to g·x: below LOUD it differs from
float64 by at most 2.8e-4 nats per cell (median 6e-8) on 300 pings 3–60 m from
an obstacle, for each preset (measured, not a bound: echoes held just below
LOUD in every beam reach ~1e-3); from x ~ 1e5 up it would lose up to 0.2 nats
where two loud cells are told apart by their difference.  On straight runs through the default maps
0.8 blocks of 16 rings per ping have a tap this loud (docs/model.md §8)."""
_X_MAX = 1e30
"""Taps are clipped to this in the float32 pass (which is redone in float64 far below it)."""


@inline
def _cells_fused(g, const, taps, peak, total):
    """Per cell its largest ℓ (``peak``) and Σ_q e^{ℓ_q − peak} (``total``), in one float32 pass.

    ``g`` (n_sectors, 8, 6, n_pad) and ``const`` (n_sectors, 8, n_pad) are the
    float32 fused layout of :func:`prepare_llr`, ``const`` less the cell's
    largest constant; ``taps`` (2, 6, n_pad) the normalised intensities, group 0
    for points 0–3 and group 1 for points 4–7; ``peak`` and ``total`` float32.
    Accurate where every tap is below :data:`LOUD`; the rings where one is not
    are redone by :func:`_cells_fused_exact`.
    """
    n_sectors = g.shape[0]
    n_pad = g.shape[3]
    a = taps[0]
    b = taps[1]
    for s in range(n_sectors):
        gs = g[s]
        cs = const[s]
        top = peak[s]
        tot = total[s]
        for n in range(n_pad):                 # vectorised along the rings
            l0 = cs[0, n]
            l1 = cs[1, n]
            l2 = cs[2, n]
            l3 = cs[3, n]
            l4 = cs[4, n]
            l5 = cs[5, n]
            l6 = cs[6, n]
            l7 = cs[7, n]
            for t in range(_FUSED_TAPS):       # a constant count: unrolled before vectorising
                xa = a[t, n]
                xb = b[t, n]
                l0 += gs[0, t, n] * xa
                l1 += gs[1, t, n] * xa
                l2 += gs[2, t, n] * xa
                l3 += gs[3, t, n] * xa
                l4 += gs[4, t, n] * xb
                l5 += gs[5, t, n] * xb
                l6 += gs[6, t, n] * xb
                l7 += gs[7, t, n] * xb
            pk = max(max(max(l0, l1), max(l2, l3)), max(max(l4, l5), max(l6, l7)))
            top[n] = pk
            tot[n] = (((exp_nonpositive_f32(l0 - pk) + exp_nonpositive_f32(l1 - pk))
                       + (exp_nonpositive_f32(l2 - pk) + exp_nonpositive_f32(l3 - pk)))
                      + ((exp_nonpositive_f32(l4 - pk) + exp_nonpositive_f32(l5 - pk))
                         + (exp_nonpositive_f32(l6 - pk) + exp_nonpositive_f32(l7 - pk))))


@inline
def _cells_fused_exact(g, const, x, gather, taps, blocks, n_blocks, cells, peak, total):
    """:func:`_cells_fused` in float64 for the blocks of rings ``blocks[:n_blocks]``.

    Block j is rings 16j … 16j + 15; their ``peak`` and ``total`` (float64) are
    overwritten.  ``g`` (n_blocks · n_sectors, 8, 6, 16) and ``const``
    (n_blocks · n_sectors, 8, 16) are the float64 fused layout by block of rings
    (row j · n_sectors + s), so that a block's weights are contiguous; tap t of
    group u at ring n is ``x[gather[u, t, 0] + n]``, copied into ``taps`` (2, 6,
    16) for the block; ``cells`` (2, n_sectors, 16) is scratch.
    """
    n_sectors = peak.shape[0]
    m = taps.shape[2]                   # read from a shape, so that the loops are vectorised
    a = taps[0]
    b = taps[1]
    for i in range(n_blocks):
        j = blocks[i]
        lo = j * m
        for u in range(2):
            for t in range(_FUSED_TAPS):
                src = x[gather[u, t, 0] + lo:gather[u, t, 0] + lo + m]
                dst = taps[u, t]
                for n in range(m):
                    dst[n] = src[n]
        for s in range(n_sectors):
            gs = g[j * n_sectors + s]
            cs = const[j * n_sectors + s]
            top = cells[0, s]
            tot = cells[1, s]
            for n in range(m):
                l0 = cs[0, n]
                l1 = cs[1, n]
                l2 = cs[2, n]
                l3 = cs[3, n]
                l4 = cs[4, n]
                l5 = cs[5, n]
                l6 = cs[6, n]
                l7 = cs[7, n]
                for t in range(_FUSED_TAPS):
                    xa = a[t, n]
                    xb = b[t, n]
                    l0 += gs[0, t, n] * xa
                    l1 += gs[1, t, n] * xa
                    l2 += gs[2, t, n] * xa
                    l3 += gs[3, t, n] * xa
                    l4 += gs[4, t, n] * xb
                    l5 += gs[5, t, n] * xb
                    l6 += gs[6, t, n] * xb
                    l7 += gs[7, t, n] * xb
                pk = max(max(max(l0, l1), max(l2, l3)), max(max(l4, l5), max(l6, l7)))
                top[n] = pk
                tot[n] = ((np.float64(exp_f32(np.float32(l0 - pk)))
                           + np.float64(exp_f32(np.float32(l1 - pk))))
                          + (np.float64(exp_f32(np.float32(l2 - pk)))
                             + np.float64(exp_f32(np.float32(l3 - pk))))
                          + ((np.float64(exp_f32(np.float32(l4 - pk)))
                              + np.float64(exp_f32(np.float32(l5 - pk))))
                             + (np.float64(exp_f32(np.float32(l6 - pk)))
                                + np.float64(exp_f32(np.float32(l7 - pk))))))
            dst_top = peak[s, lo:lo + m]
            dst_tot = total[s, lo:lo + m]
            for n in range(m):
                dst_top[n] = top[n]
                dst_tot[n] = tot[n]


@inline
def _cells_blocked(g, const, taps, ell, rel, peak, total, n_p):
    """As :func:`_cells_fused` for the general layout, in passes through ``ell`` and ``rel``.

    ``g`` (n_u, rows, taps, n_pad), ``const`` (n_u, rows, n_pad), ``taps``
    (n_u, taps, n_pad); rows are sector × bearing point, padded to blocks of four.
    """
    n_sectors = peak.shape[0]
    n_u, n_rows, n_taps, n_pad = g.shape
    # ℓ = const + Σ_taps g·x, in blocks of rows × taps so that the taps are loaded once
    for u in range(n_u):
        for r in range(0, n_rows, _ROWS):
            for n in range(n_pad):
                x0 = taps[u, 0, n]
                x1 = taps[u, 1, n]
                x2 = taps[u, 2, n]
                ell[u, r, n] = (const[u, r, n] + g[u, r, 0, n] * x0 + g[u, r, 1, n] * x1
                                + g[u, r, 2, n] * x2)
                ell[u, r + 1, n] = (const[u, r + 1, n] + g[u, r + 1, 0, n] * x0
                                    + g[u, r + 1, 1, n] * x1 + g[u, r + 1, 2, n] * x2)
                ell[u, r + 2, n] = (const[u, r + 2, n] + g[u, r + 2, 0, n] * x0
                                    + g[u, r + 2, 1, n] * x1 + g[u, r + 2, 2, n] * x2)
                ell[u, r + 3, n] = (const[u, r + 3, n] + g[u, r + 3, 0, n] * x0
                                    + g[u, r + 3, 1, n] * x1 + g[u, r + 3, 2, n] * x2)
            for t in range(_TAPS, n_taps, _TAPS):
                for n in range(n_pad):
                    x0 = taps[u, t, n]
                    x1 = taps[u, t + 1, n]
                    x2 = taps[u, t + 2, n]
                    ell[u, r, n] += (g[u, r, t, n] * x0 + g[u, r, t + 1, n] * x1
                                     + g[u, r, t + 2, n] * x2)
                    ell[u, r + 1, n] += (g[u, r + 1, t, n] * x0 + g[u, r + 1, t + 1, n] * x1
                                         + g[u, r + 1, t + 2, n] * x2)
                    ell[u, r + 2, n] += (g[u, r + 2, t, n] * x0 + g[u, r + 2, t + 1, n] * x1
                                         + g[u, r + 2, t + 2, n] * x2)
                    ell[u, r + 3, n] += (g[u, r + 3, t, n] * x0 + g[u, r + 3, t + 1, n] * x1
                                         + g[u, r + 3, t + 2, n] * x2)

    # e^{ℓ_q − peak}: the exponentials in one flat float32 pass
    for s in range(n_sectors):          # on 1-D row views, which the compiler vectorises
        top = peak[s]
        first = ell[0, s * n_p]
        for n in range(n_pad):          # (a loop: a slice assignment compiles an error message)
            top[n] = first[n]
        for u in range(n_u):
            for p in range(n_p):
                row = ell[u, s * n_p + p]
                for n in range(n_pad):
                    top[n] = max(top[n], row[n])
        for u in range(n_u):
            for p in range(n_p):
                row = ell[u, s * n_p + p]
                dst = rel[s, u * n_p + p]
                for n in range(n_pad):
                    dst[n] = np.float32(row[n] - top[n])
    flat = rel.ravel()
    for i in range(flat.size):
        flat[i] = exp_f32(flat[i])
    for s in range(n_sectors):
        for n in range(n_pad):
            total[s, n] = 0.0
        for q in range(rel.shape[1]):
            for n in range(n_pad):
                total[s, n] += rel[s, q, n]


@inline
def _nearer_max(lam, heard, n_front, n_rings, out, a, b):
    """out[n] = the largest ``lam`` of the rings n − n_front … n − 1 that are ``heard``
    (−1e30 where there is none), by doubling windows: ⌈log₂ n_front⌉ + 1 vector passes, where
    a loop over the window per ring is n_front scalar ones.  ``a`` and ``b``: scratch rows."""
    for n in range(n_rings):
        a[n] = lam[n] if heard[n] > 0.5 else -1e30
    width = 1                           # a[n]: the largest of rings n − width + 1 … n
    while 2 * width <= n_front:
        for n in range(width):
            b[n] = a[n]
        for n in range(width, n_rings):
            b[n] = max(a[n], a[n - width])
        a, b = b, a
        width *= 2
    lag = n_front - width               # width ≤ n_front < 2·width
    out[0] = -1e30
    for n in range(1, n_rings):
        out[n] = a[n - 1]
    for n in range(lag + 1, n_rings):
        out[n] = max(out[n], a[n - 1 - lag])


@jit(fastmath=FASTMATH, error_model="numpy")
def _explain_away(peak, total, belief, work, work32, rings, log_face, log_body, ring_params,
                  n_mapped, n_front, log_q, log_prior_odds, limit, out):
    """LLR of the mapped cells into ``out``, clamped and masked, from the cell stage.

    Λ = peak + ln total − ln Q; Λ̃ = ln[(1 − η) e^Λ + η e^{min(0, F)}], F the largest Λ
    of the same sector's ``n_front`` nearer rings; the cells of rings
    i−1..i+1 of every sector (guards included) but c itself explain c's positive
    evidence with the odds of ``belief`` (the predicted belief; guards: the
    prior's): LLR = ln max(L(1 + O), L + X) − ln(1 + X) where Λ̃ ≥ 0, Λ̃ elsewhere
    (:mod:`fewbeam.mapping.measurement`).  ``work`` (4, n_sectors, n_pad),
    ``work32`` (6, n_pad) float32 and ``rings`` (8, n_pad + 2) are scratch.

    Exponentials are of arguments ≤ 0 clamped at −80, so a term more than 80
    nats below its window's largest counts as e^−80 of it: that only lowers
    LLRs that remain above 77 − ln(1 + O) + … ≥ 54 nats, which ``limit`` (≤ 50)
    maps to the same output.

    Every transcendental is taken in a pass of its own over float32 arrays
    (``work32``): where a float64 value is converted in the same loop, LLVM
    vectorises it 4 wide or not at all, and a float32 log took 2.1 against
    0.8 ns per element (measured); the same float32 arguments give the same
    results, bit for bit (measured: the LLRs of 1 444 development pings and the
    beliefs of the three recorded golden episodes, against the loops before
    this layout).  The largest face Λ of the ``n_front`` (≥ 1) nearer rings
    is a running maximum over windows doubled from one ring
    (:func:`_nearer_max`, shared with the joint explanation: 4 passes for 11
    rings; the read-modify-write of 11 shifted slices did not vectorise).  Three beams: 31 →
    16 µs per ping.

    Compiled on its own, not inlined into :func:`llr_into`: inlined, its loops
    vectorised worse and the measurement update took twice as long (54 against
    28 µs per three-beam ping, measured).
    """
    n_sectors, n_pad = peak.shape
    n_rings = out.shape[1]
    informative = ring_params[0]
    valid = ring_params[1]
    face_heard = ring_params[2]
    own = work[0]           # Λ̃
    ev = work[1]            # e^{v − R_i}, v = ω + max(Λ̃, 0)
    odds = work[2]          # o = p / (1 − p)
    omega = work[3]         # ω = ln o
    arg = work32[0]         # float32 arguments and results of the transcendentals, in passes
    res = work32[1]
    arg2 = work32[2]
    res2 = work32[3]
    arg3 = work32[4]
    res3 = work32[5]
    for s in range(n_sectors):
        lam = own[s]
        top_s = peak[s]
        tot_s = total[s]
        for n in range(n_pad):
            arg[n] = np.float32(tot_s[n])
        for n in range(n_pad):
            res[n] = log_f32(arg[n])
        for n in range(n_pad):
            lam[n] = top_s[n] - log_q + res[n]
        # the largest face Λ of the rings 1 … n_front nearer (ev, odds and ω are written
        # later: scratch rows here)
        near = omega[s]
        _nearer_max(lam, face_heard, min(n_front, n_pad - 1), n_pad, near, ev[s], work[2, s])
        body_s = log_body[s]
        face_s = log_face[s]
        for n in range(n_pad):
            body = body_s[n] + min(max(near[n], -1e4), 0.0)
            face_term = face_s[n] + lam[n]
            arg[n] = np.float32(-abs(face_term - body))
            near[n] = max(face_term, body)
        for n in range(n_pad):
            res[n] = log_f32(np.float32(1.0) + exp_nonpositive_f32(arg[n]))
        for n in range(n_pad):
            lam[n] = near[n] + res[n]
    prior_odds = math.exp(log_prior_odds)
    for s in range(n_sectors):
        dst_o = odds[s]
        dst_w = omega[s]
        for n in range(n_pad):
            dst_o[n] = 0.0
            dst_w[n] = log_prior_odds
    for s in range(n_mapped):
        src = belief[s]
        dst_o = odds[s]
        dst_w = omega[s]
        for n in range(n_rings):
            p = min(max(src[n], 1e-30), 1.0 - 1e-12)
            o = p / (1.0 - p)
            dst_o[n] = o
            arg[n] = np.float32(o)
        for n in range(n_rings):
            res[n] = log_f32(arg[n])
        for n in range(n_rings):
            dst_w[n] = res[n]
    for s in range(n_mapped, n_sectors):
        dst_o = odds[s]
        for n in range(n_rings):
            dst_o[n] = prior_odds

    top = rings[0]
    sums = rings[1]
    osum = rings[2]
    top[0] = -1e30
    sums[0] = 0.0
    osum[0] = 0.0
    for n in range(n_pad + 1, n_pad + 2):
        top[n] = -1e30
        sums[n] = 0.0
        osum[n] = 0.0
    top_in = top[1:n_pad + 1]
    sums_in = sums[1:n_pad + 1]
    osum_in = osum[1:n_pad + 1]
    lam = own[0]
    w = omega[0]
    for n in range(n_pad):
        top_in[n] = w[n] + max(lam[n], 0.0)
        sums_in[n] = 0.0
        osum_in[n] = 0.0
    for s in range(1, n_sectors):
        lam = own[s]
        w = omega[s]
        for n in range(n_pad):
            top_in[n] = max(top_in[n], w[n] + max(lam[n], 0.0))
    for s in range(n_sectors):
        lam = own[s]
        w = omega[s]
        o = odds[s]
        e_s = ev[s]
        for n in range(n_pad):
            arg[n] = np.float32(w[n] + max(lam[n], 0.0) - top_in[n])
        for n in range(n_pad):
            res[n] = exp_nonpositive_f32(arg[n])
        for n in range(n_pad):
            e = res[n]
            e_s[n] = e * valid[n]
            sums_in[n] += e * valid[n]
            osum_in[n] += o[n] * valid[n]
    for n in range(n_pad):
        top_in[n] = top_in[n] * valid[n] + (valid[n] - 1.0) * 1e30

    shift = rings[3]
    beside = rings[4]
    here = rings[5]
    obeside = rings[6]
    top_lo = top[:n_rings]
    top_hi = top[2:n_rings + 2]
    sums_lo = sums[:n_rings]
    sums_hi = sums[2:n_rings + 2]
    osum_lo = osum[:n_rings]
    osum_hi = osum[2:n_rings + 2]
    for n in range(n_rings):
        m = max(max(top_lo[n], top_in[n]), top_hi[n])
        shift[n] = m
        beside[n] = (sums_lo[n] * exp_nonpositive_f32(np.float32(top_lo[n] - m))
                     + sums_hi[n] * exp_nonpositive_f32(np.float32(top_hi[n] - m)))
        here[n] = exp_nonpositive_f32(np.float32(top_in[n] - m))
        obeside[n] = osum_lo[n] + osum_hi[n]
    same = rings[7]
    for s in range(n_mapped):
        dst = out[s]
        for n in range(n_rings):
            same[n] = 0.0
            dst[n] = 0.0               # (here: the ring's other odds)
        for k in range(n_sectors):
            if k != s:
                e_k = ev[k]
                o_k = odds[k]
                for n in range(n_rings):
                    same[n] += e_k[n]
                    dst[n] += o_k[n]
        lam = own[s]
        for n in range(n_rings):
            arg[n] = np.float32(max(beside[n] + same[n] * here[n], 1e-37))
        for n in range(n_rings):
            res[n] = log_f32(arg[n])
        for n in range(n_rings):
            lt = lam[n]
            log_x = shift[n] + res[n]
            t = max(max(lt, log_x), 0.0)
            arg[n] = np.float32(lt - t)
            arg2[n] = np.float32(log_x - t)
            arg3[n] = np.float32(-t)
        for n in range(n_rings):
            res[n] = exp_nonpositive_f32(arg[n])
            res2[n] = exp_nonpositive_f32(arg2[n])
            res3[n] = exp_nonpositive_f32(arg3[n])
        for n in range(n_rings):
            e_l = res[n]
            e_x = res2[n]
            o_all = obeside[n] + dst[n]
            num = max(e_l * (1.0 + o_all), e_l + e_x)
            arg[n] = np.float32(num / (res3[n] + e_x))
        for n in range(n_rings):
            res[n] = log_f32(arg[n])
        for n in range(n_rings):
            lt = lam[n]
            value = res[n] if lt >= 0.0 else lt
            dst[n] = min(max(value, -limit), limit) * informative[n]


MAX_PICKS = 64
"""Most obstacles one ping is explained by (the greedy set's size)."""

NEIGHBOUR_RINGS = 2
"""Rings either side of a chosen cell whose taps may share its bins (recomputed after a pick):
a pulse enters its first bin and the next (``samples_per_resolution`` = 1), and the range
points of one ring may start one bin apart."""


_PICK_BLOCK = 16
"""Rings per block whose largest gain the greedy search keeps, so that a pick scans the
blocks and one block rather than every cell."""


@helper(fastmath=FASTMATH, error_model="numpy")
def _block_top(gain_s, j, n_rings):
    """The largest of ``gain_s`` over block ``j`` of :data:`_PICK_BLOCK` rings."""
    top = -1e300
    for n in range(j * _PICK_BLOCK, min((j + 1) * _PICK_BLOCK, n_rings)):
        top = max(top, gain_s[n])
    return top


@inline
def _log_add(a, b):
    """ln(e^a + e^b), float64."""
    return max(a, b) + math.log1p(math.exp(-abs(a - b)))


@inline
def _add_echo(extra, weights, rsnr, rgath, s, n, sign):
    """Add (``sign`` = 1) or remove (−1) cell (s, n)'s echo, its points' SNRs weighted by
    ``weights``, to the background ``extra`` of the bins it enters (tap by tap, point by
    point: the order that fixes each bin's sum)."""
    n_taps, n_u, n_p = rsnr.shape[1:4]
    for t in range(n_taps):
        for p in range(n_p):
            for u in range(n_u):
                extra[rgath[n, t, u]] += sign * weights[p * n_u + u] * rsnr[n, t, u, p, s]


_CELL_LANES = 16
"""Rows of the joint explanation's per-cell passes of at least this many cells are padded to
a multiple of it, so that their loops along the cells are vector loops with no remainder
(shorter rows, such as one cell's, run as scalar loops, which need no set-up)."""


@inline
def _cell_row(n_cells):
    """Length of a row of the per-cell passes of :func:`_lambda_given` for ``n_cells`` cells."""
    if n_cells < _CELL_LANES:
        return n_cells
    return -(-n_cells // _CELL_LANES) * _CELL_LANES


@jit(fastmath=FASTMATH, error_model="numpy")
def _lambda_given(n_lo, n_hi, s_lo, s_hi, x, extra, rsnr, rgath, rwork, r32, log_q, lam):
    """Λ of the cells (s, n), s_lo ≤ s < s_hi and n_lo ≤ n < n_hi, with the chosen obstacles'
    echoes ``extra`` as part of the background, into ``lam[s, n]``.  Each cell's quadrature
    log-likelihood ratios are left in ``rwork[1]``: point p·U + u of the window's cell c =
    (n − n_lo)·(s_hi − s_lo) + s − s_lo at (u·P + p)·L + c, L = ``_cell_row`` of the cells.

    ``rsnr`` is (ring, tap, range point, bearing point, sector), ``rgath`` (ring, tap,
    range point) where each is read: a ring's taps are contiguous, and the taps of one
    range point, in every sector and at every bearing, read one bin.  So 1/(1 + e) and
    x/(1 + e) are taken once per bin and laid out beside the taps (``rwork[2]``,
    ``rwork[3]``; a window of some sectors only copies its taps too, ``rwork[4]``), and each
    tap's x'·s'/(1 + s') (x' = x/(1 + e), s' = s/(1 + e)) is one float64 pass over the
    whole window; every ln(1 + s') is in a float32 pass of its own (absolute error
    < 1e-7·max(1, ln(1 + s')), where the float64 ``log1p`` stays scalar).  The sums over
    the taps are then turned to rows of one point each along the cells, so that the
    log-sum-exp (its largest ℓ, the exponentials, the sum over the points in their order)
    runs along the cells too: along a cell's eight points the loops are too short for the
    vector units.
    """
    n_taps, n_u, n_p, n_sectors = rsnr.shape[1:]
    n_q = n_p * n_u
    n_s = s_hi - s_lo
    run = n_p * n_s                     # the window's taps of one range point: one bin
    width = n_u * run
    n_w = n_hi - n_lo
    n_c = n_w * n_s
    m = _cell_row(n_c)
    term = rwork[0]                     # by ring, tap, range point, bearing point, sector
    acc = rwork[1]                      # ℓ by point, then cell (rows of m)
    tinv = rwork[2]                     # 1/(1 + e) and x/(1 + e) of each tap's bin
    txv = rwork[3]
    d32 = r32[0]
    l32 = r32[1]
    whole = n_s == n_sectors            # every sector: the window's taps are contiguous
    snr = rsnr[n_lo:n_hi].ravel() if whole else rwork[4]
    for i in range(n_w):
        for t in range(n_taps):
            gat = rgath[n_lo + i, t]
            for u in range(n_u):
                b = gat[u]
                iv = 1.0 / (1.0 + extra[b])
                xv = x[b] * iv
                base = ((i * n_taps + t) * n_u + u) * run
                dst_i = tinv[base:base + run]
                dst_x = txv[base:base + run]
                for k in range(run):
                    dst_i[k] = iv
                    dst_x[k] = xv
            if not whole:               # each sector's points, a stride of S apart
                base = (i * n_taps + t) * width
                for s in range(n_s):
                    src = rsnr[n_lo + i, t, :, :, s_lo + s]
                    dst = snr[base + s:base + width:n_s]
                    for u in range(n_u):
                        for p in range(n_p):
                            dst[u * n_p + p] = src[u, p]
    for k in range(n_w * n_taps * width):
        sp = snr[k] * tinv[k]
        d = 1.0 + sp
        term[k] = sp / d * txv[k]
        d32[k] = np.float32(min(d, 1e30))
    for k in range(n_w * n_taps * width):
        l32[k] = log_f32(d32[k])
    sums = tinv                         # ℓ by ring, then point, then sector
    for i in range(n_w):
        dst = sums[i * width:(i + 1) * width]
        for k in range(width):
            dst[k] = 0.0
        for t in range(n_taps):
            src = (i * n_taps + t) * width
            for k in range(width):
                dst[k] += term[src + k] - np.float64(l32[src + k])
    for i in range(n_w):                # into rows of one point along the cells
        for r in range(n_q):
            for k in range(n_s):
                acc[r * m + i * n_s + k] = sums[i * width + r * n_s + k]
    top = term[:m]                      # each cell's largest ℓ
    row = acc[:m]
    for c in range(m):
        top[c] = row[c]
    for r in range(1, n_q):
        row = acc[r * m:(r + 1) * m]
        for c in range(m):
            top[c] = max(top[c], row[c])
    for r in range(n_q):
        row = acc[r * m:(r + 1) * m]
        dst32 = d32[r * m:(r + 1) * m]
        for c in range(m):
            dst32[c] = np.float32(max(row[c] - top[c], -80.0))
    for k in range(n_q * m):
        l32[k] = exp_nonpositive_f32(d32[k])
    tot = txv[:m]                       # Σ_q e^{ℓ_q − top}, over the points in their order
    for c in range(m):
        tot[c] = 0.0
    for p in range(n_p):
        for u in range(n_u):
            src32 = l32[(u * n_p + p) * m:(u * n_p + p + 1) * m]
            for c in range(m):
                tot[c] += np.float64(src32[c])
    for i in range(n_w):
        for s in range(n_s):
            c = i * n_s + s
            lam[s_lo + s, n_lo + i] = top[c] + math.log(tot[c]) - log_q


@jit(fastmath=FASTMATH, error_model="numpy")
def _rewindow(bn, x, extra, rsnr, rgath, rwork, r32, log_q, lam, log_face, body, own, gain,
              top_of, arg, res):
    """Λ, Λ̃ (``own``), ω + Λ̃ (``gain``, where not chosen) and the block tops of the cells
    whose taps may share bins with ring ``bn``'s (rings bn ± NEIGHBOUR_RINGS, every sector),
    given the echoes ``extra``; return the window's rings lo, hi (lo ≤ n < hi), whose cells'
    quadrature ℓ are left in ``rwork[1]`` (:func:`_lambda_given`)."""
    n_sectors = own.shape[0]
    n_rings = rsnr.shape[0]
    lo = max(bn - NEIGHBOUR_RINGS, 0)
    hi = min(bn + NEIGHBOUR_RINGS + 1, n_rings)
    _lambda_given(lo, hi, np.int64(0), n_sectors, x, extra, rsnr, rgath, rwork, r32, log_q,
                  lam)
    n_w = hi - lo
    for s in range(n_sectors):          # Λ̃ = ln(e^{ln(1−η) + Λ} + e^{body}), in float32 passes
        for n in range(lo, hi):
            a = log_face[s, n] + lam[s, n]
            arg[s * n_w + n - lo] = np.float32(-abs(a - body[s, n]))
    for i in range(n_sectors * n_w):
        res[i] = log_f32(np.float32(1.0) + exp_nonpositive_f32(arg[i]))
    for s in range(n_sectors):
        for n in range(lo, hi):
            value = max(log_face[s, n] + lam[s, n], body[s, n]) + res[s * n_w + n - lo]
            if gain[s, n] > -1e299:         # (not chosen, informative)
                gain[s, n] += value - own[s, n]
            own[s, n] = value
        for j in range(lo // _PICK_BLOCK, (hi - 1) // _PICK_BLOCK + 1):
            top_of[s, j] = _block_top(gain[s], j, n_rings)
    return lo, hi


@jit(fastmath=FASTMATH, error_model="numpy")
def _grow(n_picks, win_lo, win_hi, x, extra, rsnr, rgath, rwork, r32, log_q, lam, log_face,
          body, own, gain, top_of, pick, w, arg, res):
    """Add to the set (``pick``, ``w`` from entry ``n_picks`` on) the cell of largest ω + Λ̃
    while one is positive, its echo to ``extra``, evaluating again the cells that share its
    bins; return the set's new size and the sum of the gains added.

    ``rwork[1]`` holds the quadrature ℓ given ``extra`` of every sector's cells of rings
    ``win_lo`` ≤ n < ``win_hi`` (the window last evaluated; none where they are equal): a
    chosen cell there needs no evaluation of its own for its echo's weights: the window's ℓ
    are computed by the same operations as the cell's own evaluation (the LLRs are unchanged
    to the bit).  About a third of the picks of a three-beam ping fall in the last window
    (8.0 of 25.1 for ``three``, 11.1 of 32.3 for ``three-fan``, 4.7 of 9.9 for ``single``;
    recorded pings of 5 maps)."""
    n_sectors = own.shape[0]
    n_rings = rsnr.shape[0]
    n_blocks = -(-n_rings // _PICK_BLOCK)
    n_q = w.shape[1]
    n_u = rgath.shape[2]
    n_p = n_q // n_u
    vals = rwork[1]                     # the chosen cell's ℓ, point p·U + u at (u·P + p)·L + c
    added = 0.0
    while n_picks < MAX_PICKS:
        best = 0.0                      # the first largest, by sector then ring, as a scan
        bs = -1
        bj = -1
        for s in range(n_sectors):
            for j in range(n_blocks):
                if top_of[s, j] > best:
                    best = top_of[s, j]
                    bs = s
                    bj = j
        if bs < 0:
            break
        bn = bj * _PICK_BLOCK
        for n in range(bj * _PICK_BLOCK, min((bj + 1) * _PICK_BLOCK, n_rings)):
            if gain[bs, n] == best:
                bn = n
                break
        added += best
        # the chosen cell's echo: its points weighted by their likelihood (given S)
        if win_lo <= bn < win_hi:
            m = _cell_row((win_hi - win_lo) * n_sectors)
            c = (bn - win_lo) * n_sectors + bs
        else:
            _lambda_given(bn, bn + 1, np.int64(bs), bs + 1, x, extra, rsnr, rgath, rwork, r32,
                          log_q, lam)
            m = _cell_row(1)
            c = 0
        top = -1e300
        for q in range(n_q):
            top = max(top, vals[q * m + c])
        tot = 0.0
        for p in range(n_p):
            for u in range(n_u):
                q = p * n_u + u
                w[n_picks, q] = math.exp(max(vals[(u * n_p + p) * m + c] - top, -80.0))
                tot += w[n_picks, q]
        # present as a face (its echo) or as the body behind a nearer face (no echo of its
        # own): the echo it adds is the face's, times the face's share of its presence
        a = log_face[bs, bn] + lam[bs, bn]
        face = math.exp(a - _log_add(a, body[bs, bn]))
        for q in range(n_q):
            w[n_picks, q] *= face / tot
        _add_echo(extra, w[n_picks], rsnr, rgath, bs, bn, 1.0)
        gain[bs, bn] = -1e300               # chosen: never again
        pick[0, n_picks] = bs
        pick[1, n_picks] = bn
        n_picks += 1
        win_lo, win_hi = _rewindow(bn, x, extra, rsnr, rgath, rwork, r32, log_q, lam, log_face,
                                   body, own, gain, top_of, arg, res)
    return n_picks, added


@inline
def _copy_rings(saved, lam, own, gain, top_of, lo, hi, direction):
    """Rings lo ≤ n < hi of Λ, Λ̃, ω + Λ̃ (every sector), and the block tops of the blocks they
    fall in, from the working arrays into ``saved`` (``direction`` 1) or back (−1)."""
    for s in range(lam.shape[0]):
        for n in range(lo, hi):
            if direction > 0:
                saved[0, s, n] = lam[s, n]
                saved[1, s, n] = own[s, n]
                saved[2, s, n] = gain[s, n]
            else:
                lam[s, n] = saved[0, s, n]
                own[s, n] = saved[1, s, n]
                gain[s, n] = saved[2, s, n]
        for j in range(lo // _PICK_BLOCK, (hi - 1) // _PICK_BLOCK + 1):
            if direction > 0:
                saved[3, s, j] = top_of[s, j]
            else:
                top_of[s, j] = saved[3, s, j]


@inline
def _direct_ell(x, rgath, direct_g, direct_const, direct_tap, s, n, q):
    """ℓ of quadrature point q of cell (s, n) over its loudest beam's taps alone, given no
    other echo (``rgath``: where each tap is read; ``direct_tap``: that beam's first tap)."""
    u = q % rgath.shape[2]
    ell = direct_const[s, n, q]
    for t in range(direct_g.shape[3]):
        ell += direct_g[s, n, q, t] * x[rgath[n, direct_tap[s, n] + t, u]]
    return ell


@inline
def _hide_indirect(x, rgath, direct_g, direct_const, direct_tap, lam, gain, informative, log_q,
                   hidden):
    """Mark (``hidden`` 1) and take out of the search (``gain`` −1e300) the informative cells
    that the first growth may not choose: those not more likely present than absent given
    the ping alone (ω + Λ̃ ≤ 0), and those whose loudest beam alone does not argue for a point
    there (Λ over that beam's taps, given no other echo, ≤ 0: Σ_q e^{ℓ_q} ≤ Q); 0 elsewhere.
    ``direct_g``, ``direct_const``, ``direct_tap`` (S, N, Q, T), (S, N, Q), (S, N):
    ``MeasurementModel.direct_tables``, the beam as its first tap.  With one beam, its taps
    are all the cell's, and that Λ is the cell stage's ``lam`` (no other echo yet)."""
    n_sectors, n_rings, n_q = direct_const.shape
    one_beam = direct_g.shape[3] == rgath.shape[1]
    for s in range(n_sectors):
        for n in range(n_rings):
            hidden[s, n] = 0.0
            if informative[n] < 0.5:
                continue
            supported = False
            if gain[s, n] > 0.0 and one_beam:
                supported = lam[s, n] > 0.0
            elif gain[s, n] > 0.0:
                top = -1e300
                for q in range(n_q):
                    top = max(top, _direct_ell(x, rgath, direct_g, direct_const, direct_tap,
                                               s, n, q))
                if top > log_q:                 # one point alone: Σ_q e^{ℓ_q} > Q
                    supported = True
                elif top > 0.0:
                    tot = 0.0
                    for q in range(n_q):
                        tot += math.exp(_direct_ell(x, rgath, direct_g, direct_const,
                                                    direct_tap, s, n, q) - top)
                    supported = top + math.log(tot) - log_q > 0.0
            if not supported:
                hidden[s, n] = 1.0
                gain[s, n] = -1e300


@jit(fastmath=FASTMATH, error_model="numpy")
def _explain_jointly(peak, total, belief, x, rsnr, rgath, direct_g, direct_const, direct_tap,
                     extra, extra_saved, cells, pick, w, rwork, r32, work32, log_face, log_body,
                     ring_params, n_mapped, n_front, log_q, log_prior_odds, limit, out):
    """LLR of the mapped cells, explaining the ping by a set of obstacles chosen greedily,
    then improved by exchange moves.

    The set S starts empty; the cell whose posterior log-odds ω + Λ̃ (Λ̃ given S) is largest
    and positive joins it, its echo (the mean of its quadrature points weighted by their
    likelihood) becomes part of the background, and the cells that share its bins are
    evaluated again; until no cell is more likely present than absent.  The set is grown
    twice: first among the cells whose loudest beam alone argues for them (the faces each
    beam hears, :func:`_hide_indirect`), then among all.  Then each cell the
    search chose first in a mapped sector is taken out in turn, and the set grown again
    without it; the new set is kept where its log posterior odds (the sum of the gains with
    which its cells joined) is higher.  Each cell's LLR is then its Λ̃ given S (given S less
    itself for the cells of S).
    """
    n_sectors, n_pad = peak.shape
    n_rings = out.shape[1]
    informative = ring_params[0]
    face_heard = ring_params[2]
    lam = cells[0]
    body = cells[1]
    own = cells[2]
    arg = work32[0]                     # float32 passes of their own, so that they vectorise
    res = work32[1]
    for i in range(extra.size):
        extra[i] = 0.0
    for s in range(n_sectors):
        top_s = peak[s]
        tot_s = total[s]
        lam_s = lam[s]
        for n in range(n_pad):
            arg[n] = np.float32(max(tot_s[n], 1e-30))
        for n in range(n_pad):
            res[n] = log_f32(arg[n])
        for n in range(n_pad):
            lam_s[n] = top_s[n] + res[n] - log_q
    gain = cells[3]                     # ω + Λ̃: the posterior log-odds of a cell alone
    omega = cells[5]                    # ω: the prior log-odds of a cell
    for s in range(n_sectors):
        lam_s = lam[s]
        own_s = own[s]
        body_s = body[s]
        _nearer_max(lam_s, face_heard, n_front, n_rings, body_s, own_s, gain[s])
        for n in range(n_rings):
            body_s[n] = log_body[s, n] + min(body_s[n], 0.0)
            a = log_face[s, n] + lam_s[n]
            own_s[n] = max(a, body_s[n])
            arg[n] = np.float32(-abs(a - body_s[n]))
        for n in range(n_rings):
            res[n] = log_f32(np.float32(1.0) + exp_nonpositive_f32(arg[n]))
        for n in range(n_rings):
            own_s[n] += res[n]
    for s in range(n_sectors):
        own_s = own[s]
        gain_s = gain[s]
        if s < n_mapped:
            src = belief[s]
            for n in range(n_rings):
                p = min(max(src[n], 1e-30), 1.0 - 1e-12)
                arg[n] = np.float32(p / (1.0 - p))
            for n in range(n_rings):
                res[n] = log_f32(arg[n])
        else:
            for n in range(n_rings):
                res[n] = log_prior_odds
        for n in range(n_rings):
            omega[s, n] = res[n]
            gain_s[n] = res[n] + own_s[n] if informative[n] > 0.5 else -1e300
    top_of = cells[4]                   # each block of _PICK_BLOCK rings' largest gain
    n_blocks = -(-n_rings // _PICK_BLOCK)
    # the faces first: each beam's own evidence explained before a cell that only other
    # beams' lobes argue for may take it up (docs/model.md §4.2, step 2, *the faces first*)
    hidden = cells[10]
    _hide_indirect(x, rgath, direct_g, direct_const, direct_tap, lam, gain, informative, log_q,
                   hidden)
    for s in range(n_sectors):
        for j in range(n_blocks):
            top_of[s, j] = _block_top(gain[s], j, n_rings)
    n_picks, _ = _grow(np.int64(0), np.int64(0), np.int64(0), x, extra, rsnr, rgath, rwork, r32,
                       log_q, lam, log_face, body, own, gain, top_of, pick, w, arg, res)
    for s in range(n_sectors):
        for n in range(n_rings):
            if hidden[s, n] > 0.5:
                gain[s, n] = omega[s, n] + own[s, n]
        for j in range(n_blocks):
            top_of[s, j] = _block_top(gain[s], j, n_rings)
    n_picks, _ = _grow(n_picks, np.int64(0), np.int64(0), x, extra, rsnr, rgath, rwork, r32,
                       log_q, lam, log_face, body, own, gain, top_of, pick, w, arg, res)
    # exchange moves: the set without each of its first cells (mapped sectors), grown again
    saved = cells[6:10]                 # Λ, Λ̃, ω + Λ̃ and block tops of the set as it stands:
    copy_into(saved[0], lam)            # a trial changes only the rings within NEIGHBOUR_RINGS
    copy_into(saved[1], own)            # of the cells it takes out or adds, so only those are
    copy_into(saved[2], gain)           # put back (rejected) or kept (accepted). (copy_into:
    copy_into(saved[3], top_of)         # a slice assignment compiles a formatted shape-
    copy_into(extra_saved, extra)       # mismatch message at every site, ~5 s of compilation)
    for k in range(n_picks):
        s = pick[0, k]
        n = pick[1, k]
        if s < 0 or s >= n_mapped:
            continue
        _add_echo(extra, w[k], rsnr, rgath, s, n, -1.0)
        win_lo, win_hi = _rewindow(n, x, extra, rsnr, rgath, rwork, r32, log_q, lam, log_face,
                                   body, own, gain, top_of, arg, res)
        # the set's log posterior odds against no obstacle is the sum of its gains as they
        # were chosen; without the cell it falls by the cell's gain given the others
        change = -(omega[s, n] + own[s, n])
        n_more, added = _grow(n_picks, win_lo, win_hi, x, extra, rsnr, rgath, rwork, r32, log_q,
                              lam, log_face, body, own, gain, top_of, pick, w, arg, res)
        lo = n
        hi = n
        for j in range(n_picks, n_more):
            lo = min(lo, pick[1, j])
            hi = max(hi, pick[1, j])
        lo = max(lo - NEIGHBOUR_RINGS, 0)
        hi = min(hi + NEIGHBOUR_RINGS + 1, n_rings)
        if change + added > 0.0:
            pick[0, k] = -1             # left out; still never chosen again
            n_picks = n_more
            _copy_rings(saved, lam, own, gain, top_of, lo, hi, 1)
            copy_into(extra_saved, extra)
        else:
            _copy_rings(saved, lam, own, gain, top_of, lo, hi, -1)
            copy_into(extra, extra_saved)
            for j in range(n_picks, n_more):    # (the trial's choices are not the set's)
                pick[0, j] = -1
    # the cells of S: given S less themselves
    for k in range(n_picks):
        s = pick[0, k]
        n = pick[1, k]
        if s < 0:
            continue
        _add_echo(extra, w[k], rsnr, rgath, s, n, -1.0)
        _lambda_given(n, n + 1, np.int64(s), s + 1, x, extra, rsnr, rgath, rwork, r32, log_q,
                      lam)
        _add_echo(extra, w[k], rsnr, rgath, s, n, 1.0)
        own[s, n] = _log_add(log_face[s, n] + lam[s, n], body[s, n])
    for s in range(n_mapped):
        for n in range(n_rings):
            out[s, n] = min(max(own[s, n], -limit), limit) * informative[n]


class LLRLayout(NamedTuple):
    """The constant layouts of the compiled LLR of one measurement model (:func:`prepare_llr`)."""

    g: np.ndarray               # weights s/(1+s): float64 fused by block of rings, or blocked
    const: np.ndarray           # −Σ ln(1+s) per point, same layout as ``g``
    g32: np.ndarray             # fused layout only: the weights in float32 (else a dummy)
    const32: np.ndarray         # fused layout only: const less each cell's largest, float32
    const_ref: np.ndarray       # fused layout only: each cell's largest const
    gather: np.ndarray          # where each tap is read in the padded intensity rows
    inv_background: np.ndarray  # 1/B per beam and bin, flattened
    ring_params: np.ndarray     # (3, n_pad): informative, valid, face heard
    log_face: np.ndarray        # (n_sectors, n_pad) ln(1 − η)
    log_body: np.ndarray        # (n_sectors, n_pad) ln η
    n_points: int               # bearing points per sector (P)
    n_mapped: int               # the grid's sectors (the guards follow)
    n_front: int                # rings an obstacle's face may lie nearer than its body
    log_q: float                # ln(quadrature size)
    log_prior_odds: float       # ln(π / (1 − π)): the guards' odds
    limit: float                # the LLR clamp, nats
    row_width: int              # length of a beam's padded intensity row
    margin: int                 # leading zeros of a row (taps before bin 0)
    fused: bool                 # which layout
    joint: bool                 # explain each ping jointly (a greedy set of obstacles)
    rsnr: np.ndarray            # (N, BT, U, P, S) SNR of every tap of every point, ring-major
    rgath: np.ndarray           # (N, BT, U) where each range point's tap is read in the
    #                             padded intensity (the same at every bearing, in every sector)
    direct_g: np.ndarray        # (S, N, Q, T) s/(1 + s) of each cell's loudest beam's taps,
    direct_const: np.ndarray    # (S, N, Q) their −Σ ln(1 + s), and (S, N) that beam's first
    direct_tap: np.ndarray      # tap of the B·T (the model's direct_tables; read via rgath)


class LLRScratch(NamedTuple):
    """Working arrays of one user of an :class:`LLRLayout` (:func:`new_llr_scratch`)."""

    x: np.ndarray
    taps: np.ndarray
    taps32: np.ndarray
    cells32: np.ndarray
    loudest: np.ndarray
    loud: np.ndarray
    ell: np.ndarray
    rel: np.ndarray
    cells: np.ndarray
    rings: np.ndarray
    work32: np.ndarray
    jextra: np.ndarray          # (2, ·) echoes of the chosen obstacles, per padded intensity
    #                             index, and their copy before an exchange move
    jcells: np.ndarray          # (11, S, n_pad): Λ (conditional), body term, Λ̃, ω + Λ̃, the
    #                             largest ω + Λ̃ of each block of _PICK_BLOCK rings, ω,
    #                             copies of Λ, Λ̃, ω + Λ̃ and the block tops before a move, and
    #                             the cells the first growth may not choose
    jpick: np.ndarray           # (2, MAX_PICKS) int64
    jw: np.ndarray              # (MAX_PICKS, Q) echo weights of each pick
    jwork: np.ndarray           # (5, W·BT·S·Q), W = 2·NEIGHBOUR_RINGS + 1: tap terms, ℓ per
    #                             point, each tap's 1/(1 + e) and x/(1 + e), and the taps of a
    #                             window of some sectors (_lambda_given)
    jwork32: np.ndarray         # (2, W·BT·S·Q) float32: 1 + s', its logarithm


@inline
def _normalise(intensity, layout, x):
    """x = z / B of one ping (``intensity`` (n_beams, n_bins), µPa²), into rows of
    ``layout.row_width`` after a margin of ``layout.margin`` (the padding stays zero)."""
    n_beams, n_bins = intensity.shape
    row_width, margin, inv_background = layout.row_width, layout.margin, layout.inv_background
    for b in range(n_beams):
        dst = x[b * row_width + margin:b * row_width + margin + n_bins]
        inv = inv_background[b * n_bins:(b + 1) * n_bins]
        src = intensity[b]
        for k in range(n_bins):
            dst[k] = src[k] * inv[k]


@helper(fastmath=FASTMATH, error_model="numpy")
def _fused_stage(intensity, layout, scratch):
    """The cell stage of the fused layout: each cell's largest ℓ and Σ e^(ℓ − largest) of one
    ping (``intensity`` (n_beams, n_bins), µPa²) into ``scratch.cells[0]`` and ``[1]``."""
    g, const, g32, const32 = layout.g, layout.const, layout.g32, layout.const32
    const_ref, gather = layout.const_ref, layout.gather
    x, taps, taps32, cells32 = scratch.x, scratch.taps, scratch.taps32, scratch.cells32
    loudest, loud, ell, cells = scratch.loudest, scratch.loud, scratch.ell, scratch.cells
    _normalise(intensity, layout, x)
    # tap t of group u at ring n is x[start + n]
    n_group, n_taps, n_pad = taps32.shape
    for u in range(n_group):
        for t in range(n_taps):
            start = gather[u, t, 0]
            dst = taps32[u, t]
            src = x[start:start + n_pad]
            for n in range(n_pad):          # (finite in float32 even at ±200 dB)
                dst[n] = np.float32(min(src[n], _X_MAX))
    _cells_fused(g32, const32, taps32, cells32[0], cells32[1])
    n_sectors = const_ref.shape[0]
    for s in range(n_sectors):
        top = cells[0, s]
        tot = cells[1, s]
        top32 = cells32[0, s]
        tot32 = cells32[1, s]
        ref = const_ref[s]
        for n in range(n_pad):
            top[n] = np.float64(top32[n]) + ref[n]
            tot[n] = np.float64(tot32[n])
    # the blocks of 16 rings with a loud tap, listed without a branch
    a0, a1, a2, a3, a4, a5 = taps32[0, 0], taps32[0, 1], taps32[0, 2], taps32[0, 3], \
        taps32[0, 4], taps32[0, 5]
    b0, b1, b2, b3, b4, b5 = taps32[1, 0], taps32[1, 1], taps32[1, 2], taps32[1, 3], \
        taps32[1, 4], taps32[1, 5]
    for n in range(n_pad):
        loudest[n] = max(max(max(max(a0[n], a1[n]), max(a2[n], a3[n])),
                             max(max(a4[n], a5[n]), max(b0[n], b1[n]))),
                         max(max(b2[n], b3[n]), max(b4[n], b5[n])))
    n_loud = 0
    m = taps.shape[2]
    for j in range(n_pad // m):
        block = loudest[j * m:(j + 1) * m]
        top32 = block[0]
        for n in range(1, m):
            top32 = max(top32, block[n])
        loud[n_loud] = j
        n_loud += top32 >= LOUD
    # (in this layout ``taps`` and ``ell`` are the redo's scratch for one block)
    _cells_fused_exact(g, const, x, gather, taps, loud, n_loud, ell, cells[0], cells[1])


@helper(fastmath=FASTMATH, error_model="numpy")
def _blocked_stage(intensity, layout, scratch):
    """:func:`_fused_stage` of the blocked layout."""
    g, const, gather, n_p = layout.g, layout.const, layout.gather, layout.n_points
    x, taps, ell, rel, cells = scratch.x, scratch.taps, scratch.ell, scratch.rel, scratch.cells
    _normalise(intensity, layout, x)
    n_group, n_taps, n_pad = taps.shape
    for u in range(n_group):
        for t in range(n_taps):
            for n in range(n_pad):
                taps[u, t, n] = x[gather[u, t, n]]
    _cells_blocked(g, const, taps, ell, rel, cells[0], cells[1], n_p)


@inline
def _joint_arguments(out, belief, layout, scratch):
    """The arguments of :func:`_explain_jointly` for the cell stage in ``scratch``, into
    ``out`` (in compiled code and in Python alike)."""
    cells = scratch.cells
    return (cells[0], cells[1], belief, scratch.x, layout.rsnr, layout.rgath,
            layout.direct_g, layout.direct_const, layout.direct_tap, scratch.jextra[0],
            scratch.jextra[1], scratch.jcells, scratch.jpick, scratch.jw, scratch.jwork,
            scratch.jwork32, scratch.work32, layout.log_face, layout.log_body,
            layout.ring_params, layout.n_mapped, layout.n_front, layout.log_q,
            layout.log_prior_odds, layout.limit, out)


@inline
def _pairwise_arguments(out, belief, layout, scratch):
    """The arguments of :func:`_explain_away` for the cell stage in ``scratch``, into ``out``."""
    cells = scratch.cells
    return (cells[0], cells[1], belief, cells[2:], scratch.work32, scratch.rings,
            layout.log_face, layout.log_body, layout.ring_params, layout.n_mapped,
            layout.n_front, layout.log_q, layout.log_prior_odds, layout.limit, out)


@jit(fastmath=FASTMATH, error_model="numpy")
def llr_into(out, intensity, belief, layout, scratch):
    """Per-cell LLR of one ping into ``out``; see MeasurementModel.llr_from_intensity.

    ``intensity`` is the ping's linear intensity (n_beams, n_bins), µPa²;
    ``belief`` (n_sectors, n_rings) the predicted belief it is explained against;
    ``out`` receives the LLR, shape (n_sectors, n_rings), nats; ``layout``
    from :func:`prepare_llr`, ``scratch`` from :func:`new_llr_scratch`.  The
    call allocates nothing.  :func:`llr_kernels` gives the same function for one layout's
    kind only, in two halves (what the episode loop calls: the other kinds are then not
    compiled).
    """
    if layout.fused:
        _fused_stage(intensity, layout, scratch)
    else:
        _blocked_stage(intensity, layout, scratch)
    if layout.joint:
        _explain_jointly(*_joint_arguments(out, belief, layout, scratch))
    else:
        _explain_away(*_pairwise_arguments(out, belief, layout, scratch))


# The two halves of llr_into, each compiled, optimised and cached on its own: the cell stage
# of a layout's kind (fused or blocked) calls the explanation (joint or pairwise), which it is
# given as a fewbeam.jit.Kernel of _explain_jointly or _explain_away, through its address, so
# that neither is optimised again inside the other, and a first run compiles them in two
# processes at once (episode.warm_up).  Four functions of their own, not closures made by one
# factory: numba's on-disk cache names a function by its qualified name, which closures of one
# factory share.
@jit(fastmath=FASTMATH, error_model="numpy")
def _llr_fused_joint(out, intensity, belief, layout, scratch, explain):
    _fused_stage(intensity, layout, scratch)
    explain(*_joint_arguments(out, belief, layout, scratch))


@jit(fastmath=FASTMATH, error_model="numpy")
def _llr_fused_pairwise(out, intensity, belief, layout, scratch, explain):
    _fused_stage(intensity, layout, scratch)
    explain(*_pairwise_arguments(out, belief, layout, scratch))


@jit(fastmath=FASTMATH, error_model="numpy")
def _llr_blocked_joint(out, intensity, belief, layout, scratch, explain):
    _blocked_stage(intensity, layout, scratch)
    explain(*_joint_arguments(out, belief, layout, scratch))


@jit(fastmath=FASTMATH, error_model="numpy")
def _llr_blocked_pairwise(out, intensity, belief, layout, scratch, explain):
    _blocked_stage(intensity, layout, scratch)
    explain(*_pairwise_arguments(out, belief, layout, scratch))


def llr_kernel(layout):
    """The cell stage of :func:`llr_into` for ``layout``'s kind (fused or blocked, joint or
    pairwise) only: ``stage(out, intensity, belief, layout, scratch, explain)``, which ends
    by calling ``explain``, the kernel of the explanation (:func:`llr_kernels`)."""
    return {(True, True): _llr_fused_joint, (True, False): _llr_fused_pairwise,
            (False, True): _llr_blocked_joint,
            (False, False): _llr_blocked_pairwise}[bool(layout.fused), bool(layout.joint)]


def llr_kernels(out, intensity, belief, layout, scratch):
    """:func:`llr_into` for arrays typed like these, as two :class:`~fewbeam.jit.Kernel`
    objects: ``(stage, explain)``, where ``stage(out, intensity, belief, layout, scratch,
    explain)`` is the same LLR as ``llr_into(out, intensity, belief, layout, scratch)``, to
    the bit.  Only ``layout``'s kind is compiled (:func:`llr_kernel`), each half on its own
    (what the episode loop and the onboard system call)."""
    if layout.joint:
        explain = Kernel.of(_explain_jointly, *_joint_arguments(out, belief, layout, scratch))
    else:
        explain = Kernel.of(_explain_away, *_pairwise_arguments(out, belief, layout, scratch))
    return Kernel.of(llr_kernel(layout), out, intensity, belief, layout, scratch, explain), explain


def prepare_llr(model, limit: float, *, fused: bool | None = None
                ) -> tuple[LLRLayout, LLRScratch]:
    """The compiled LLR's layout for a measurement model, and a first scratch for it.

    ``model`` is a :class:`~fewbeam.mapping.measurement.MeasurementModel`,
    ``limit`` its ``LLR_LIMIT``; ``fused``: the fused layout (None: where it fits;
    True raises ``ValueError`` where it does not).

    Rings are padded with zero weights to a multiple of 16 (fused layout) or 8
    (blocked); the window sums see the padded rings as absent.  The fused layout
    (see the section comment) is used where the model's quadrature and taps fit
    it, in float32, with a float64 copy by block of 16 rings for the loud rings;
    otherwise rows (sector × bearing point) are padded to a multiple of four
    and taps to a multiple of three, with zero weights and gathers of bin 0,
    so the blocked loops need no remainders.
    """
    n_sectors, n_p, n_u = model.quadrature_shape
    g = model.g
    n_taps, n_rings = g.shape[1], g.shape[2]
    n_beams, n_bins = model.inv_background.shape
    first = model.first_bin                                     # (n_rings, n_u)
    fits = (((n_u == 2 and n_p <= _FUSED_POINTS // 2) or (n_u == 1 and n_p <= _FUSED_POINTS))
            and n_taps <= _FUSED_TAPS and n_rings > 1 and bool(np.all(np.diff(first, axis=0) == 1)))
    if fused and not fits:
        raise ValueError(f"the fused layout holds up to {_FUSED_POINTS} quadrature points and "
                         f"{_FUSED_TAPS} taps per point, on cells one bin long; this model has "
                         f"{n_p} x {n_u} points and {n_taps} taps")
    fused = fits if fused is None else bool(fused)
    if model.n_front < 1:                       # the nearest-face maximum's windows
        raise ValueError(f"the explaining away needs a face depth n_front of at least one "
                         f"ring; this model has {model.n_front}")
    lanes = _EXACT_BLOCK if fused else _LANES
    n_pad = -(-n_rings // lanes) * lanes
    ring_params = np.zeros((3, n_pad))
    ring_params[0, :n_rings] = model.informative
    ring_params[1, :n_rings] = 1.0
    ring_params[2, :n_rings] = model.face_heard
    log_face = np.zeros((n_sectors, n_pad))
    log_face[:, :n_rings] = model.log_face
    log_body = np.full((n_sectors, n_pad), -80.0)
    log_body[:, :n_rings] = model.log_body
    if model.explanation == "joint":
        # A guard enters the joint explanation only through ω + Λ̃ and its face share, so
        # its own prior odds, ring by ring, are carried by its face and body terms over the
        # scalar odds the kernel reads (both shifted alike: the face share is unchanged).
        shift = model.guard_log_odds - model.log_prior_odds
        log_face[model.n_mapped:, :n_rings] += shift
        log_body[model.n_mapped:, :n_rings] += shift
    if fused:
        m = n_taps // n_beams - 1                                # bins per pulse, straddled
        margin = max(0, -int(first.min()))
        row_width = margin + max(n_bins, int(first[0].max()) + m + n_pad)
        point = np.arange(n_p)[:, None] + (_FUSED_POINTS // 2) * np.arange(n_u)[None, :]  # (P, U)
        g_fast = np.zeros((n_sectors, _FUSED_POINTS, _FUSED_TAPS, n_pad))
        const = np.full((n_sectors, _FUSED_POINTS, n_pad), _PAD_LOG)
        const[:, :, n_rings:] = 0.0
        rows = g.reshape(n_sectors, n_p, n_u, n_taps, n_rings)
        model_const = model.const.reshape(n_sectors, n_p, n_u, n_rings)
        for p in range(n_p):
            for u in range(n_u):
                g_fast[:, point[p, u], :n_taps, :n_rings] = rows[:, p, u]
                const[:, point[p, u], :n_rings] = model_const[:, p, u]
        tap = np.arange(n_taps)
        # unused taps read a row of zeros after the beams' rows
        gather = np.full((2, _FUSED_TAPS, 1), n_beams * row_width, dtype=np.intp)
        for group in range(2):
            u = min(group, n_u - 1)                              # one range point: both groups
            gather[group, :n_taps, 0] = ((tap // (m + 1)) * row_width + margin
                                         + first[0, u] + tap % (m + 1))
        # float32 pass: ℓ less the cell's largest constant, which keeps the float32 sums small
        used = const > 0.5 * _PAD_LOG
        const_ref = np.where(used, const, -np.inf).max(axis=1)
        const_ref[~np.isfinite(const_ref)] = 0.0
        const32 = np.where(used, const - const_ref[:, None, :], _PAD_LOG).astype(np.float32)
        g32 = g_fast.astype(np.float32)
        # float64 redo of the loud rings: by block of 16 rings, each block contiguous
        n_blocks = n_pad // _EXACT_BLOCK
        g_fast = np.ascontiguousarray(
            g_fast.reshape(n_sectors, _FUSED_POINTS, _FUSED_TAPS, n_blocks, _EXACT_BLOCK)
            .transpose(3, 0, 1, 2, 4)).reshape(n_blocks * n_sectors, _FUSED_POINTS, _FUSED_TAPS,
                                               _EXACT_BLOCK)
        const = np.ascontiguousarray(
            const.reshape(n_sectors, _FUSED_POINTS, n_blocks, _EXACT_BLOCK)
            .transpose(2, 0, 1, 3)).reshape(n_blocks * n_sectors, _FUSED_POINTS, _EXACT_BLOCK)
        x = np.zeros(n_beams * row_width + n_pad)
        taps = np.zeros((2, _FUSED_TAPS, _EXACT_BLOCK))
        taps32 = np.zeros((2, _FUSED_TAPS, n_pad), dtype=np.float32)
        cells32 = np.zeros((2, n_sectors, n_pad), dtype=np.float32)
        loudest = np.zeros(n_pad, dtype=np.float32)
        loud = np.zeros(n_blocks, dtype=np.intp)
        ell = np.zeros((2, n_sectors, _EXACT_BLOCK))        # a redone block's peak, total
        rel = np.zeros((1, 1, 1), dtype=np.float32)
    else:
        n_rows = n_sectors * n_p
        rows_pad = -(-n_rows // _ROWS) * _ROWS
        taps_pad = -(-n_taps // _TAPS) * _TAPS
        # the model's rows are (s·P + p)·U + u; here they are [u, s·P + p]
        g_fast = np.zeros((n_u, rows_pad, taps_pad, n_pad))
        g_fast[:, :n_rows, :n_taps, :n_rings] = (g.reshape(n_rows, n_u, n_taps, n_rings)
                                                 .transpose(1, 0, 2, 3))
        const = np.zeros((n_u, rows_pad, n_pad))
        const[:, :n_rows, :n_rings] = (model.const.reshape(n_sectors, n_p, n_u, n_rings)
                                       .transpose(2, 0, 1, 3).reshape(n_u, n_rows, n_rings))
        gather = np.zeros((n_u, taps_pad, n_pad), dtype=np.intp)
        gather[:, :n_taps, :n_rings] = model.gather
        margin, row_width = 0, n_bins
        x = np.zeros(n_beams * n_bins)
        taps = np.zeros((n_u, taps_pad, n_pad))
        ell = np.zeros((n_u, rows_pad, n_pad))
        rel = np.zeros((n_sectors, n_p * n_u, n_pad), dtype=np.float32)
        g32 = np.zeros((1, 1, 1, 1), dtype=np.float32)
        const32 = np.zeros((1, 1, 1), dtype=np.float32)
        const_ref = np.zeros((1, 1))
        taps32 = np.zeros((1, 1, 1), dtype=np.float32)
        cells32 = np.zeros((1, 1, 1), dtype=np.float32)
        loudest = np.zeros(1, dtype=np.float32)
        loud = np.zeros(1, dtype=np.intp)
    joint = model.explanation == "joint"
    n_q = n_p * n_u
    if joint:                   # the joint explanation's tables (a pairwise model: dummies)
        # the model's rows are (s·P + p)·U + u; here (ring, tap, u, p, s)
        snr = (g / np.clip(1.0 - g, 1e-300, None)).reshape(n_sectors, n_p, n_u, n_taps, n_rings)
        rsnr = np.ascontiguousarray(snr.transpose(4, 3, 2, 1, 0))
        rgath = np.empty((n_rings, n_taps, n_u), dtype=np.intp)  # the same in every sector
        for u in range(n_u):
            flat = model.gather[u]                                   # (BT, N) b·K + k
            rgath[:, :, u] = ((flat // n_bins) * row_width + margin + flat % n_bins).T
        n_cells = (2 * NEIGHBOUR_RINGS + 1) * n_sectors
        n_work = max(n_cells * n_taps * n_q, n_q * _cell_row(n_cells))
        d_g, d_const, d_beam = model.direct_tables           # (S, Q, T, N), (S, Q, N), (S, N)
        direct_g = np.ascontiguousarray(d_g.transpose(0, 3, 1, 2))
        direct_const = np.ascontiguousarray(d_const.transpose(0, 2, 1))
        direct_tap = np.ascontiguousarray(d_beam * d_g.shape[2], dtype=np.intp)
    else:
        rsnr = np.zeros((1, 1, 1, 1, 1))
        rgath = np.zeros((1, 1, 1), dtype=np.intp)
        n_work = 1
        direct_g = np.zeros((1, 1, 1, 1))
        direct_const = np.zeros((1, 1, 1))
        direct_tap = np.zeros((1, 1), dtype=np.intp)
    scratch = new_llr_scratch(LLRScratch(    # (the shapes; aligned copies of zeros)
        x, taps, taps32, cells32, loudest, loud, ell, rel, np.zeros((6, n_sectors, n_pad)),
        np.zeros((8, n_pad + 2)), np.zeros((6, n_pad), dtype=np.float32), np.zeros((2, x.size)),
        np.zeros((11, n_sectors, n_pad)), np.zeros((2, MAX_PICKS), dtype=np.int64),
        np.zeros((MAX_PICKS, n_q)), np.zeros((5, n_work)), np.zeros((2, n_work), dtype=np.float32)))
    layout = LLRLayout(g_fast, const, g32, const32, const_ref, gather,
                       np.ascontiguousarray(model.inv_background, dtype=float).ravel(),
                       ring_params, log_face, log_body, int(n_p), int(model.n_mapped),
                       int(model.n_front), float(model.log_q), float(model.log_prior_odds),
                       float(limit), int(row_width), int(margin), bool(fused), bool(joint),
                       rsnr, rgath, direct_g, direct_const, direct_tap)
    return layout, scratch


SCRATCH_ALIGN = 64
"""Bytes (a cache line, one 512-bit vector) on which every scratch array starts.

numpy aligns its arrays to 16 bytes only, so a vector loop over a scratch row
split one load or store in two across cache lines, or not, from one process
to the next: the joint explanation's 5-ring window took 2.28 µs with its
scratch 8 bytes past a line, 1.87 µs on one (measured, ``three``, recorded
pings).  Alignment changes no value: each element is computed alike."""


def _zeros_aligned(shape, dtype) -> np.ndarray:
    """Zeros of ``shape`` and ``dtype`` whose data start on a :data:`SCRATCH_ALIGN` boundary."""
    dtype = np.dtype(dtype)
    size = int(np.prod(shape)) * dtype.itemsize
    buffer = np.zeros(size + SCRATCH_ALIGN, dtype=np.uint8)
    start = -buffer.ctypes.data % SCRATCH_ALIGN
    return buffer[start:start + size].view(dtype).reshape(shape)


def new_llr_scratch(scratch: LLRScratch) -> LLRScratch:
    """Scratch arrays of the shapes of ``scratch``, of their own, for another concurrent user.

    They start as zeros: the padding of the intensity rows must read as zero.  Each starts
    on a :data:`SCRATCH_ALIGN` boundary.
    """
    return LLRScratch(*(_zeros_aligned(a.shape, a.dtype) for a in scratch))


