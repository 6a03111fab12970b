"""Optional compiled kernels for the per-ping hot paths.

The pure-NumPy implementations in :mod:`fewbeam.sonar` and
:mod:`fewbeam.mapping` are the reference; a NumPy call costs microseconds of
overhead, and a ping or an onboard step is ~25 small calls.  When `numba` is
installed (``pip install "fewbeam[fast]"``) the functions here fuse each hot
path into one compiled loop that computes the same quantities; where their
arithmetic differs (float32 exponentials and logarithms, summation order) the
differences are bounded in docs/model.md §8, and the tests run both paths and
compare them.  Set the environment variable ``FEWBEAM_PURE_NUMPY=1`` to force
the NumPy path.

Every cached kernel, every helper it inlines and every type whose fields it
reads live in this one file (see :func:`_jit`).
"""

from __future__ import annotations

import math
import os
from typing import NamedTuple

import numpy as np

try:  # pragma: no cover - depends on the environment
    if os.environ.get("FEWBEAM_PURE_NUMPY", "") not in ("", "0"):
        raise ImportError("disabled by FEWBEAM_PURE_NUMPY")
    import numba
except ImportError:  # pragma: no cover
    numba = None

AVAILABLE = numba is not None
"""Whether the compiled kernels are in use."""

ALIAS_CHECKS = 256
"""How many run-time overlap checks LLVM may emit to vectorise one loop (its default is 8).

numba cannot tell LLVM that two arrays do not overlap, so a loop that writes
one array and reads others is vectorised behind checks of their address
ranges, and not at all beyond the budget; the fused measurement pass reads 68
rows.  Raising the budget is process-wide (it is an LLVM option, set when this
module is imported).  It changes no result of fewbeam's kernels: where arrays
do overlap the checks take the scalar loop, and none of them lets the compiler
reorder a sum.  Other numba code in the process compiled with ``fastmath``
reassociation may now vectorise a loop it did not, and sum in another order."""

if numba is not None:  # pragma: no cover - depends on the environment
    import llvmlite.binding

    llvmlite.binding.set_option("fewbeam", f"-runtime-memory-check-threshold={ALIAS_CHECKS}")
    llvmlite.binding.set_option("fewbeam", f"-vectorize-memory-check-threshold={ALIAS_CHECKS}")


FASTMATH = {"nnan", "ninf", "nsz", "arcp", "contract", "afn"}
"""fastmath without ``reassoc``: reassociation would fold the two-constant
range reductions of :func:`exp_f32` and :func:`log_f32` into one and lose digits."""


def _jit(fn, *, fastmath=False, cache=True, error_model="python"):
    """numba.njit, cached on disk where a cache location is writable, else compiled per process.

    numba invalidates a cached function only when *its own* source file
    changes, so every cached kernel, every helper it inlines and every type
    whose fields it reads (:class:`PolicyConstants`) live in this file.
    """
    if numba is None:
        return None
    options = dict(fastmath=fastmath, nogil=True, error_model=error_model)
    if cache:
        try:
            return numba.njit(cache=True, **options)(fn)
        except RuntimeError:        # "cannot cache ...: no locator available" (read-only)
            pass
    return numba.njit(**options)(fn)


def _inline(fn):
    """Callable as is from Python, and inlined into the compiled kernels that call it."""
    if numba is None:
        return fn
    return numba.extending.register_jitable(inline="always")(fn)


@_inline
def _exp_reduced(r, t):
    """e^r · 2^k for the reduced argument |r| ≤ ln2/2 and t = x·log2(e) + 1.5·2^23 + 127,
    whose low bits hold k + 127: e^r = 1 + r + r²·q(r), q a cubic fitted for
    relative error (3.7e-7 as evaluated in float32, a few float32 ulps; a quartic
    would give 7e-9, which float32 cannot hold)."""
    q = (((np.float32(0.008186302) * r + np.float32(0.041840017)) * r
          + np.float32(0.16668347)) * r + np.float32(0.49999693))
    scale = np.int32(np.float32(t).view(np.int32) << 23).view(np.float32)   # k + 127 → 2^k
    return (q * (r * r) + r + np.float32(1.0)) * scale


@_inline
def exp_f32(x):
    """e^x of a float32 ``x`` clamped to [−80, 80], relative error < 4e-7.

    Cody–Waite reduction x = k ln2 + r, |r| ≤ ln2/2, with k rounded by the
    1.5·2^23 trick so that its bits give 2^k by one shift; e^r by
    :func:`_exp_reduced`.
    """
    x = min(max(x, np.float32(-80.0)), np.float32(80.0))
    t = x * np.float32(1.4426950408889634) + np.float32(12583039.0)   # 1.5·2^23 + 127
    k = t - np.float32(12583039.0)
    r = x - k * np.float32(0.693359375)
    r = r + k * np.float32(2.12194440e-4)                             # ln2 = 0.693359375 − 2.12e-4
    return _exp_reduced(r, t)


@_inline
def exp_nonpositive_f32(x):
    """e^x of a float32 ``x`` ≤ 0 (clamped below at −80), relative error < 6e-7.

    :func:`exp_f32` with a one-step reduction r = x − k·ln2 in one fused
    multiply-add (without one, as on processors or numba targets without FMA,
    the error is < 1e-6 for x ≥ −17 and < 5e-6 below) and no upper clamp, for
    the measurement pass's eight exponentials per cell (arguments ℓ − max ℓ) and
    the explaining away's (all ≤ 0).
    """
    x = max(x, np.float32(-80.0))
    t = x * np.float32(1.4426950408889634) + np.float32(12583039.0)   # 1.5·2^23 + 127
    k = t - np.float32(12583039.0)
    r = x - k * np.float32(0.6931471805599453)
    return _exp_reduced(r, t)


@_inline
def log_f32(y):
    """ln y of a positive normal float32 ``y``, absolute error < 1e-7 · max(1, |ln y|).

    Exponent and mantissa from the bits, mantissa folded into [√½, √2), and
    the Cephes ``logf`` polynomial in m − 1.
    """
    bits = np.float32(y).view(np.int32)
    mantissa = np.int32((bits & np.int32(0x007FFFFF)) | np.int32(0x3F000000)).view(np.float32)
    exponent = np.float32(np.int32(bits >> 23)) - np.float32(126.0)   # y = m·2^e, m ∈ [½, 1)
    small = np.float32(mantissa < np.float32(0.70710678))             # branch-free select
    exponent = exponent - small
    x = mantissa * (np.float32(1.0) + small) - np.float32(1.0)
    z = x * x
    z4 = z * z                          # Estrin's scheme: a dependency chain of 4, not 9
    p = (((np.float32(3.3333331174e-1) - np.float32(2.4999993993e-1) * x)
          + (np.float32(2.0000714765e-1) - np.float32(1.6668057665e-1) * x) * z)
         + z4 * (((np.float32(1.4249322787e-1) - np.float32(1.2420140846e-1) * x)
                  + (np.float32(1.1676998740e-1) - np.float32(1.1514610310e-1) * x) * z)
                 + np.float32(7.0376836292e-2) * z4))
    y = p * x * z - exponent * np.float32(2.12194440e-4) - np.float32(0.5) * z
    return x + y + exponent * np.float32(0.693359375)


def _echo_intensity(x_m, y_m, lateral, sag, share, pose_x, pose_y, heading, gain, az_origin,
                    az_step, absorption_per_m, r0, bin_length, n_bins, m):
    """Mean echo intensity per beam and bin; see PingSimulator.echo_intensity."""
    n_beams = gain.shape[0]
    out = np.zeros((n_beams, n_bins))
    c = math.cos(heading)
    s = math.sin(heading)
    n, k_points = lateral.shape
    inv_step = 1.0 / az_step
    inv_len = 1.0 / bin_length
    beyond = r0 + (n_bins + 1.0) * bin_length       # echoes from farther land in no bin
    for i in range(n):
        dx = x_m[i] - pose_x
        dy = y_m[i] - pose_y
        forward = dx * c + dy * s
        left = dy * c - dx * s
        centre = math.hypot(forward, left)
        if centre - math.hypot(lateral[i, 0], sag[i, 0]) > beyond:
            continue                                    # (its points are on a circle round it)
        beta = math.atan2(left, forward)
        for k in range(k_points):
            along = centre - sag[i, k]
            lat = lateral[i, k]
            r = math.hypot(along, lat)
            bearing = math.atan2(lat, along) + beta
            index = int((bearing - az_origin) * inv_step + 0.5)
            if r < 1.0:
                r = 1.0
            r2 = r * r
            prop = share[i] * math.exp(-absorption_per_m * r) / (r2 * r2)
            p = (r - r0) * inv_len
            if p < -1.0:
                p = -1.0
            if p > n_bins + 0.5:
                p = n_bins + 0.5
            first = math.floor(p)
            frac = p - first
            first_bin = int(first)
            for b in range(n_beams):
                level = gain[b, index] * prop
                for j in range(m + 1):
                    bin_ = first_bin + j
                    if bin_ < 0 or bin_ >= n_bins:
                        continue
                    if j == 0:
                        out[b, bin_] += level - level * frac
                    elif j == m:
                        out[b, bin_] += level * frac
                    else:
                        out[b, bin_] += level
    return out


# --------------------------------------------------------------------------- measurement
# Fast compiled per-cell LLR of one ping, for fusing into bigger compiled loops.
#
# Computes the same quantity as
# :meth:`fewbeam.mapping.measurement.MeasurementModel.llr_from_intensity_numpy`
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
# * the explaining-away denominator and Λ's logarithm merged into one logarithm
#   per cell, with per-ring factors;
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
_BIG_SHIFT = 40.0
"""Above this window maximum M the denominator is taken as M + ln π + ln(e^−M/π + others)
rather than ln(1 + π e^M·others), so that no factor overflows float32."""


@_inline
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


@_inline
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


@_inline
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
        top[:] = ell[0, s * n_p]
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


@_inline
def _explain_away(peak, total, scaled, rings, ring_params, out, log_q, log_pi, limit):
    """LLR = Λ − ln[1 + π Σ_{k≠c} (e^{Λ_k} − 1)_+] per cell into ``out``, clamped and masked.

    Λ = peak + ln total − ln Q from the cell stage; ``scaled`` and ``rings`` are scratch.
    """
    n_sectors, n_rings = out.shape
    n_pad = peak.shape[1]
    # Explaining away over the positive parts P = max(Λ, 0).  Per ring a shift
    # R ≥ max P (max of peak, within ln Q), e^{P − R} = max(total·e^{peak − ln Q − R}, e^{−R});
    # rings n and R live at index n + 1, with zeros for the absent rings at both ends.
    ring_max = rings[0]
    ring_sum = rings[1]
    floor = rings[2]
    valid = ring_params[2]
    ring_max[0] = 0.0
    ring_sum[0] = 0.0
    ring_max[n_pad + 1] = 0.0
    ring_sum[n_pad + 1] = 0.0
    for n in range(n_pad):
        ring_max[n + 1] = max(peak[0, n], 0.0)
        ring_sum[n + 1] = 0.0
    for s in range(1, n_sectors):
        for n in range(n_pad):
            ring_max[n + 1] = max(ring_max[n + 1], peak[s, n])
    for n in range(n_pad):
        floor[n] = exp_nonpositive_f32(np.float32(-ring_max[n + 1]))
    for s in range(n_sectors):
        for n in range(n_pad):
            rel = np.float32(peak[s, n] - log_q - ring_max[n + 1])      # ≤ 0: R ≥ peak
            e = max(total[s, n] * exp_nonpositive_f32(rel), floor[n])
            scaled[s, n] = e
            ring_sum[n + 1] += e * valid[n]

    # others = Σ_{k≠c} e^{P_k − M} − (|W| − 1)·e^{−M} over the window's shift M, and
    # LLR = Λ − ln(1 + π e^M·others) = peak − a + ln(total / max(b + c·others, b)), with
    # a, b, c per ring chosen so that nothing overflows float32.
    a = rings[3]
    b = rings[4]
    b_window = rings[5]
    c_here = rings[6]
    n_window_others = ring_params[0]
    informative = ring_params[1]
    pi = math.exp(log_pi)
    for n in range(n_rings):
        shift = max(max(ring_max[n], ring_max[n + 1]), ring_max[n + 2])
        e_minus = exp_nonpositive_f32(np.float32(-shift))
        big = shift > _BIG_SHIFT
        a[n] = log_q + (shift + log_pi if big else 0.0)
        b_ring = e_minus / pi if big else 1.0
        b[n] = b_ring
        c = 1.0 if big else pi / e_minus
        here = exp_nonpositive_f32(np.float32(ring_max[n + 1] - shift))
        c_here[n] = c * here
        window = (ring_sum[n] * exp_nonpositive_f32(np.float32(ring_max[n] - shift))
                  + ring_sum[n + 1] * here
                  + ring_sum[n + 2] * exp_nonpositive_f32(np.float32(ring_max[n + 2] - shift)))
        b_window[n] = b_ring + c * (window - n_window_others[n] * e_minus)
    for s in range(n_sectors):
        for n in range(n_rings):
            denom = max(b_window[n] - c_here[n] * scaled[s, n], b[n])
            value = (peak[s, n] - a[n]) + log_f32(np.float32(total[s, n] / denom))
            out[s, n] = min(max(value, -limit), limit) * informative[n]


def _llr(intensity, out, g, const, g32, const32, const_ref, gather, inv_background, ring_params,
         x, taps, taps32, cells32, loudest, loud, ell, rel, cells, rings, n_p, log_q, log_pi,
         limit, row_width, margin, fused):
    """Per-cell LLR of one ping into ``out``; see MeasurementModel.llr_from_intensity.

    ``intensity`` is the ping's linear intensity (n_beams, n_bins), µPa²;
    ``out`` receives the LLR, shape (n_sectors, n_rings), nats.  All the other
    arguments come from :func:`prepare_llr` (``x`` to ``rings`` are scratch); the
    call allocates nothing.
    """
    n_beams, n_bins = intensity.shape
    for b in range(n_beams):            # x = z / B, into rows of ``row_width`` after a margin
        dst = x[b * row_width + margin:b * row_width + margin + n_bins]
        inv = inv_background[b * n_bins:(b + 1) * n_bins]
        src = intensity[b]
        for k in range(n_bins):
            dst[k] = src[k] * inv[k]
    if fused:                           # tap t of group u at ring n is x[start + n]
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
    else:
        n_group, n_taps, n_pad = taps.shape
        for u in range(n_group):
            for t in range(n_taps):
                for n in range(n_pad):
                    taps[u, t, n] = x[gather[u, t, n]]
        _cells_blocked(g, const, taps, ell, rel, cells[0], cells[1], n_p)
    _explain_away(cells[0], cells[1], cells[2], rings, ring_params, out, log_q, log_pi, limit)


def prepare_llr(model, limit: float, *, fused: bool | None = None) -> tuple:
    """The arguments of :func:`_llr` after (intensity, out), built once per model.

    ``model`` is a :class:`~fewbeam.mapping.measurement.MeasurementModel`,
    ``limit`` its ``LLR_LIMIT``; ``fused``: the fused layout (None: where it fits;
    True raises ``ValueError`` where it does not).

    Rings are padded with zero weights to a multiple of 16 (fused layout) or 8
    (blocked); the window sums see the padded rings as absent.  The fused layout
    (see the section comment) is used where the model's quadrature and taps fit
    it, in float32, with a float64 copy by block of 16 rings for the loud rings;
    otherwise rows (sector × bearing
    point) are padded to a multiple of four and taps to a multiple of three,
    with zero weights and gathers of bin 0, so the blocked loops need no
    remainders.
    """
    n_sectors, n_p, n_u = model._shape
    g = model._g
    n_taps, n_rings = g.shape[1], g.shape[2]
    n_beams, n_bins = model._inv_background.shape
    first = model._first_bin                                     # (n_rings, n_u)
    fits = (((n_u == 2 and n_p <= _FUSED_POINTS // 2) or (n_u == 1 and n_p <= _FUSED_POINTS))
            and n_taps <= _FUSED_TAPS and n_rings > 1 and bool(np.all(np.diff(first, axis=0) == 1)))
    if fused and not fits:
        raise ValueError(f"the fused layout holds up to {_FUSED_POINTS} quadrature points and "
                         f"{_FUSED_TAPS} taps per point, on cells one bin long; this model has "
                         f"{n_p} x {n_u} points and {n_taps} taps")
    fused = fits if fused is None else bool(fused)
    lanes = _EXACT_BLOCK if fused else _LANES
    n_pad = -(-n_rings // lanes) * lanes
    ring_params = np.zeros((3, n_pad))
    ring_params[0, :n_rings] = model._n_window_others
    ring_params[1, :n_rings] = model._informative_mask
    ring_params[2, :n_rings] = 1.0
    if fused:
        m = n_taps // n_beams - 1                                # bins per pulse, straddled
        margin = max(0, -int(first.min()))
        row_width = margin + max(n_bins, int(first[0].max()) + m + n_pad)
        point = np.arange(n_p)[:, None] + (_FUSED_POINTS // 2) * np.arange(n_u)[None, :]  # (P, U)
        g_fast = np.zeros((n_sectors, _FUSED_POINTS, _FUSED_TAPS, n_pad))
        const = np.full((n_sectors, _FUSED_POINTS, n_pad), _PAD_LOG)
        const[:, :, n_rings:] = 0.0
        rows = g.reshape(n_sectors, n_p, n_u, n_taps, n_rings)
        model_const = model._const.reshape(n_sectors, n_p, n_u, n_rings)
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
        const[:, :n_rows, :n_rings] = (model._const.reshape(n_sectors, n_p, n_u, n_rings)
                                       .transpose(2, 0, 1, 3).reshape(n_u, n_rows, n_rings))
        gather = np.zeros((n_u, taps_pad, n_pad), dtype=np.intp)
        gather[:, :n_taps, :n_rings] = model._gather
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
    scratch = (x, taps, taps32, cells32, loudest, loud, ell, rel, np.zeros((3, n_sectors, n_pad)),
               np.zeros((7, n_pad + 2)))
    return (g_fast, const, g32, const32, const_ref, gather, model._inv_background_flat,
            ring_params, *scratch, n_p, model._log_q, model._log_pi, float(limit), row_width,
            margin, fused)


_SCRATCH = slice(8, 18)
"""Where the scratch arrays sit in :func:`prepare_llr`'s tuple."""


def new_llr_scratch(arguments: tuple) -> tuple:
    """:func:`prepare_llr`'s tuple with scratch arrays of its own, for a second concurrent user.

    They start as zeros: the padding of the intensity rows must read as zero.
    """
    own = tuple(np.zeros_like(a) for a in arguments[_SCRATCH])
    return arguments[:_SCRATCH.start] + own + arguments[_SCRATCH.stop:]


log_likelihood_ratio = _jit(_llr, fastmath=FASTMATH, error_model="numpy")
"""Compiled :func:`_llr` (None without numba or with FEWBEAM_PURE_NUMPY set); call as
``log_likelihood_ratio(intensity, out, *prepare_llr(model, limit))``."""


def _bayes_update(belief, llr, limit, scratch, out):
    """Log-odds update with clamping, into ``out``; see fewbeam.mapping.update.bayes_update.

    With g = e^{LLR}: p' = p·g / (1 − p + p·g), clamped to [σ(−L), σ(L)], which
    is logit p' = clamp(logit p + LLR, −L, L) (σ is monotone) with one
    exponential and one division per cell.  ``out`` may be ``belief``;
    ``scratch`` (same shape) must be neither.  The exponentials are taken in
    float32 (:func:`exp_f32`: on the odds a relative error of |LLR|·2^-24 from
    rounding the argument, at most 2.7e-6, plus 4e-7, against ~1e-16 for a
    float64 exp at three times the cost) in a first pass of their own:
    that loop and the arithmetic loop each vectorise, the fused loop does not.
    """
    flat_b = belief.ravel()
    flat_l = llr.ravel()
    flat_o = out.ravel()
    gain = scratch.ravel()
    lo = 1.0 / (1.0 + math.exp(limit))
    hi = 1.0 / (1.0 + math.exp(-limit))
    for i in range(flat_b.size):
        gain[i] = exp_f32(np.float32(min(max(flat_l[i], -2.0 * limit), 2.0 * limit)))
    for i in range(flat_b.size):
        p = min(max(flat_b[i], lo), hi)
        weighted = p * gain[i]
        flat_o[i] = min(max(weighted / (1.0 - p + weighted), lo), hi)


def _csr_predict(data, indices, indptr, belief_flat, prior_entering, out):
    """out = matrix @ belief + prior·entering for a CSR matrix (``out`` not ``belief_flat``)."""
    for i in range(indptr.size - 1):
        acc = prior_entering[i]
        for j in range(indptr[i], indptr[i + 1]):
            acc += data[j] * belief_flat[indices[j]]
        out[i] = acc


def _factored_predict(bands, dst, src, offset, rotation, belief, prior_entering, scratch, out):
    """out = kron(R, I)·(T·belief) + prior·entering, T as bands (motion.translation_bands).

    ``belief``, ``prior_entering``, ``scratch`` and ``out`` are (n_sectors,
    n_rings); ``out`` and ``scratch`` must not be ``belief``.
    """
    n_pairs, width, n = bands.shape
    n_sectors = rotation.shape[0]
    scratch[:] = 0.0
    for p in range(n_pairs):          # contiguous 1-D slices: the loops vectorise
        acc = scratch[dst[p]]
        row = belief[src[p]]
        w = 0
        while w + 4 <= width:         # four diagonals at a time where all four are inside
            shift = offset[p] + w
            lo, hi = max(0, -shift), min(n, n - shift - 3)
            if hi > lo:
                a = acc[lo:hi]
                b0, b1 = bands[p, w, lo:hi], bands[p, w + 1, lo:hi]
                b2, b3 = bands[p, w + 2, lo:hi], bands[p, w + 3, lo:hi]
                r0, r1 = row[lo + shift:hi + shift], row[lo + shift + 1:hi + shift + 1]
                r2, r3 = row[lo + shift + 2:hi + shift + 2], row[lo + shift + 3:hi + shift + 3]
                for i in range(hi - lo):
                    a[i] += b0[i] * r0[i] + b1[i] * r1[i] + b2[i] * r2[i] + b3[i] * r3[i]
            else:
                lo, hi = 0, 0
            for k in range(4):        # the few cells near the ends that some diagonals miss
                band = bands[p, w + k]
                s = shift + k
                for i in range(max(0, -s), min(lo, n - s)):
                    acc[i] += band[i] * row[i + s]
                for i in range(max(hi, max(0, -s)), min(n, n - s)):
                    acc[i] += band[i] * row[i + s]
            w += 4
        for k in range(w, width):
            band = bands[p, k]
            s = offset[p] + k
            for i in range(max(0, -s), min(n, n - s)):
                acc[i] += band[i] * row[i + s]
    for d in range(n_sectors):
        row = out[d]
        base = prior_entering[d]
        r = rotation[d]
        s = 0
        while s + 2 <= n_sectors:     # two sectors per pass
            r0, r1 = r[s], r[s + 1]
            m0, m1 = scratch[s], scratch[s + 1]
            if s == 0:
                for i in range(n):
                    row[i] = base[i] + r0 * m0[i] + r1 * m1[i]
            else:
                for i in range(n):
                    row[i] += r0 * m0[i] + r1 * m1[i]
            s += 2
        if s < n_sectors:
            r0 = r[s]
            m0 = scratch[s]
            if s == 0:
                for i in range(n):
                    row[i] = base[i] + r0 * m0[i]
            else:
                for i in range(n):
                    row[i] += r0 * m0[i]


# --------------------------------------------------------------------------- the loop
# The vehicle's onboard step and the whole episode, compiled (see fewbeam._engine).
# They live here, with the kernels they call, so that numba's on-disk cache is
# invalidated when any of them changes.

NEVER, EXPECTED_LOSS, SINGLE_BEAM, ORACLE = range(4)
"""Policy kinds the compiled loop knows."""


class PolicyConstants(NamedTuple):
    """A policy's constants for the compiled loop (built by ``onboard.policy_constants``).

    Defined here, beside the cached functions that read its fields, because
    numba compiles a field access to a position and invalidates its disk
    cache only when this file changes.

    Dummy arrays of the right rank stand in for what a policy does not use,
    so that all policies share one compiled specialisation.  The settings are
    the *policy's own* (its config, table and vehicle radius); the command
    that executes an action uses the scenario's steering gain and turn-rate
    limit, as the Python loop does.
    """

    kind: int
    action_turn: np.ndarray
    steering_gain: float
    n_levels: int
    max_turn: float
    error_step: float
    n_errors: int
    q_by_error: np.ndarray
    deviation: np.ndarray
    unseen: np.ndarray
    signs: np.ndarray
    collision_cost: float
    reversal_cost: float
    clear_probability: float
    u_zone: np.ndarray
    threshold: float
    turn_action: int
    straight_x: np.ndarray
    straight_y: np.ndarray
    turns_x: np.ndarray
    turns_y: np.ndarray
    safety_margin: float
    oracle_radius: float
    oracle_step: float


def _matvec(rows, vector, out):
    """out[a] = rows[a] · vector (compiled with fastmath: vector lanes; both loops call it)."""
    for a in range(rows.shape[0]):
        acc = 0.0
        for j in range(vector.size):
            acc += rows[a, j] * vector[j]
        out[a] = acc


def _command_level(choice, heading, action_turn, steering_gain, max_turn, n_levels):
    """Quantised yaw-rate level of an action (avoidance.yaw_rate_command + Scenario.yaw_level)."""
    if action_turn[choice] == 0.0:
        error = (heading + math.pi) % (2.0 * math.pi) - math.pi
        command = max(-max_turn, min(max_turn, -steering_gain * error))
    else:
        command = action_turn[choice] * max_turn
    frac = (command + max_turn) / (2.0 * max_turn)
    return int(round(min(max(frac, 0.0), 1.0) * (n_levels - 1)))


def _onboard_update(motion, measurement, level, belief, predicted, llr, scratch,
                    log_odds_limit, intensity):
    """Predict ``belief`` with yaw level ``level`` (none if < 0), then the Bayes update with a ping.

    ``motion`` = (translation bands, their destination and source sectors and
    ring offsets, rotation block per yaw level, prior·entering per level)
    (see motion.translation_bands); ``measurement`` = :func:`prepare_llr`'s
    tuple; ``predicted``, ``llr`` and ``scratch`` are scratch of the belief's
    shape.  ``belief`` is updated in place.
    """
    bands, dst, src, offset, rotation, prior_entering = motion
    source = belief
    if level >= 0:
        factored_predict(bands, dst, src, offset, rotation[level], belief, prior_entering[level],
                         scratch, predicted)
        source = predicted
    log_likelihood_ratio(intensity, llr, *measurement)
    bayes_update(source, llr, log_odds_limit, scratch, belief)


def _onboard_decide(c, belief, p_actions, risk, last_sign, heading):
    """(action index, encounter side) for the belief and heading; see avoidance's policies.

    ``c`` is the policy's :class:`PolicyConstants`; ``last_sign`` the side
    of the current encounter (−1, 0, +1); ``p_actions`` and ``risk`` scratch of
    one value per action.
    """
    choice = 0
    if c.kind == EXPECTED_LOSS or c.kind == SINGLE_BEAM:
        error = (heading + math.pi) % (2.0 * math.pi) - math.pi
        k = int(round(error / c.error_step)) + (c.n_errors - 1) // 2
        k = min(max(k, 0), c.n_errors - 1)
        flat = belief.ravel()
        p = p_actions
        if c.kind == EXPECTED_LOSS:
            matvec(c.q_by_error[k], flat, p)
            for a in range(p.size):
                reversal = c.reversal_cost if c.signs[a] * last_sign < 0.0 else 0.0
                risk[a] = (c.deviation[k, a] + reversal
                           + c.collision_cost * (p[a] + c.unseen[k, a]))
            for a in range(1, p.size):
                if risk[a] < risk[choice]:
                    choice = a
            if choice:
                last_sign = c.signs[choice]
            elif p[0] + c.unseen[k, 0] < c.clear_probability:
                last_sign = 0.0
        else:
            matvec(c.u_zone[k:k + 1], flat, p)
            p1 = min(p[0], 1.0 - 1e-12)
            if p1 / (1.0 - p1) > c.threshold:
                choice = c.turn_action
    return choice, last_sign


def _episode(state, start, length_m, width_m, time_limit_s, interval_s, substeps, surge_m_s,
             surge_bias, surge_noise, yaw_bias, yaw_noise, vehicle_radius, ox, oy, oradius,
             lateral, sag, share, rayleigh, background, amplitude_scale, h_gain_sl, az_origin,
             az_step, absorption_per_m, r0, bin_length, m, sector_lo, sector_hi, cell_length,
             sensor_rng, motion_rng):
    """One episode; returns (outcome code, time, path, closest, interventions, pings, detected).

    The loop of episode.run_episode, step for step (see there).  ``state`` =
    (motion, measurement, policy constants, initial belief, belief, predicted,
    llr, scratch, p_actions, risk, log_odds_limit): see :func:`_onboard_update`
    and :func:`_onboard_decide`; the belief and scratch are overwritten.
    """
    (motion, measurement, pc, initial, belief, predicted, llr, scratch, p_actions, risk,
     log_odds_limit) = state
    kind, action_turn, n_levels, max_turn = pc.kind, pc.action_turn, pc.n_levels, pc.max_turn
    needs_sonar = kind == EXPECTED_LOSS or kind == SINGLE_BEAM
    n_beams, n_bins = background.shape
    n_sectors, n_rings = initial.shape
    n_obstacles = ox.size
    n_actions = action_turn.size
    x, y, heading = start[0], start[1], start[2]
    belief[:] = initial
    level = -1
    last_sign = 0.0
    detected = np.full(n_obstacles, np.nan)
    detect_beyond = (n_rings * cell_length + oradius + 1.0) ** 2
    contact = oradius + vehicle_radius
    closest = math.inf
    path = 0.0
    interventions = 0
    t = 0.0
    pings = 0
    outcome = 3
    dt = interval_s / substeps
    intensity = np.empty((n_beams, n_bins))
    while t < time_limit_s:
        if needs_sonar:
            # 1. the ping, from the true pose (PingSimulator.ping)
            echo = echo_intensity(ox, oy, lateral, sag, share, x, y, heading, h_gain_sl,
                                  az_origin, az_step, absorption_per_m, r0, bin_length, n_bins, m)
            if rayleigh:
                intensity = sensor_rng.standard_exponential((n_beams, n_bins))
                for b in range(n_beams):
                    for k in range(n_bins):
                        intensity[b, k] *= background[b, k] + echo[b, k]
            else:
                re = sensor_rng.standard_normal((n_beams, n_bins))
                im = sensor_rng.standard_normal((n_beams, n_bins))
                for b in range(n_beams):
                    for k in range(n_bins):
                        a = math.sqrt(echo[b, k]) + amplitude_scale[b, k] * re[b, k]
                        c = amplitude_scale[b, k] * im[b, k]
                        intensity[b, k] = a * a + c * c
            # 2.–3. predict and update; the first detection of each obstacle's near side
            onboard_update(motion, measurement, level, belief, predicted, llr, scratch,
                           log_odds_limit, intensity)
            ch, sh = math.cos(heading), math.sin(heading)
            for i in range(n_obstacles):
                if detected[i] == detected[i]:
                    continue
                dx, dy = ox[i] - x, oy[i] - y
                if dx * dx + dy * dy > detect_beyond[i]:
                    continue                    # out of the grid's range: cannot be detected
                forward, left = dx * ch + dy * sh, dy * ch - dx * sh
                rng_m = math.sqrt(forward * forward + left * left) - oradius[i]
                ring = int(rng_m // cell_length)
                if rng_m < 0.0 or ring >= n_rings:
                    continue
                azimuth = math.atan2(left, forward)
                j = -1
                while j + 1 < n_sectors and sector_lo[j + 1] <= azimuth:
                    j += 1
                if j >= 0 and azimuth < sector_hi[j] and belief[j, ring] > 0.5:
                    detected[i] = rng_m
        pings += 1

        # 4. decide
        if needs_sonar:
            choice, last_sign = onboard_decide(pc, belief, p_actions, risk, last_sign, heading)
        else:
            choice = 0
            if kind == ORACLE and n_obstacles:
                best = -math.inf
                ch, sh = math.cos(heading), math.sin(heading)
                for a in range(n_actions):
                    if action_turn[a] == 0.0:       # steering to the goal: per heading error
                        error = (heading + math.pi) % (2.0 * math.pi) - math.pi
                        k = int(round(error / pc.oracle_step)) + (pc.straight_x.shape[0] - 1) // 2
                        lx, ly = pc.straight_x[k], pc.straight_y[k]
                    else:
                        lx, ly = pc.turns_x[a], pc.turns_y[a]
                    gap = math.inf
                    for p in range(lx.size):
                        px = x + ch * lx[p] - sh * ly[p]
                        py = y + sh * lx[p] + ch * ly[p]
                        for i in range(n_obstacles):
                            d = (math.hypot(px - ox[i], py - oy[i]) - oradius[i]
                                 - pc.oracle_radius)
                            if d < gap:
                                gap = d
                    if a == 0 and gap > pc.safety_margin:
                        break
                    if gap > best:
                        best = gap
                        choice = a
        level = command_level(choice, heading, action_turn, pc.steering_gain, max_turn, n_levels)
        if choice:
            interventions += 1
        command = -max_turn + 2.0 * max_turn * level / (n_levels - 1)

        # 5. the true vehicle (vehicle.step), and contact at every sub-step
        command = min(max(command, -max_turn), max_turn)
        surge = np.full(substeps, surge_m_s + surge_bias)
        yaw = np.full(substeps, command + yaw_bias)
        if surge_noise > 0.0:
            surge += surge_noise * motion_rng.standard_normal(substeps)
        if yaw_noise > 0.0:
            yaw += yaw_noise * motion_rng.standard_normal(substeps)
        travelled = 0.0
        for s in range(substeps):
            v = max(surge[s], 0.0)
            dh = yaw[s] * dt
            if abs(dh) < 1e-9:
                dist = v * dt
                mid = heading + 0.5 * dh
                x, y = x + dist * math.cos(mid), y + dist * math.sin(mid)
            else:
                radius = v / yaw[s]
                x, y = (x + radius * (math.sin(heading + dh) - math.sin(heading)),
                        y - radius * (math.cos(heading + dh) - math.cos(heading)))
            heading = heading + dh
            travelled += v * dt
            for i in range(n_obstacles):
                dx, dy = x - ox[i], y - oy[i]
                reach = closest + contact[i]
                if reach > 0.0 and dx * dx + dy * dy > reach * reach * (1.0 + 1e-9):
                    continue                    # farther than the closest approach so far
                gap = math.hypot(dx, dy) - contact[i]
                if gap < closest:
                    closest = gap
        path += travelled
        t += interval_s
        if n_obstacles and closest < 0.0:
            outcome = 1
            break
        if x >= length_m:
            outcome = 0
            break
        if not (0.0 <= y <= width_m) or x < 0.0:
            outcome = 2
            break
    return outcome, t, path, closest, interventions, pings, detected


echo_intensity = _jit(_echo_intensity)
bayes_update = _jit(_bayes_update, fastmath=FASTMATH)
csr_predict = _jit(_csr_predict)
factored_predict = _jit(_factored_predict)
matvec = _jit(_matvec, fastmath=True)
command_level = _jit(_command_level)
onboard_update = _jit(_onboard_update)
onboard_decide = _jit(_onboard_decide)
episode = _jit(_episode)
