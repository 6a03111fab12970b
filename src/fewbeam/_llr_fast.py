"""Fast compiled per-cell LLR of one ping, for fusing into bigger compiled loops.

Computes the same quantity as
:meth:`fewbeam.mapping.measurement.MeasurementModel.llr_from_intensity_numpy`
(quadrature log-likelihood ratios, log-sum-exp over the quadrature, explaining
away across rings i−1..i+1, clamp, informative mask) about three times faster
than a straightforward compiled loop over the same layout (three-beam preset
on this 2-core Zen 1: ~39 µs instead of ~110 µs per call from Python):

* layouts built once by :func:`prepare`, padded so that every inner loop runs
  along contiguous rings with no remainder;
* branch-free float32 ``exp`` and ``log`` (:func:`exp_f32`, :func:`log_f32`)
  that the compiler inlines and vectorizes, where the library calls stay scalar;
* the explaining-away denominator and Λ's logarithm merged into one logarithm
  per cell, with per-ring factors;
* loops that write one array each: LLVM vectorizes a loop only if its run-time
  aliasing checks stay within budget (numba cannot mark arrays ``noalias``),
  and ``error_model="numpy"`` so that a division does not add a branch.

The products accumulate in float64 as in the reference: float32 weights or
sums lose ~1e-3 where a strong echo meets weights close to one.  They are
now the largest cost (~10 µs, bound by loads on Zen 1).  Every exponential
is of an argument clamped to ±80, where the reference would underflow to
zero or overflow; that changes only values whose magnitude is beyond ~75
and which the ±``LLR_LIMIT`` clamp (50) maps to the same output.
"""

from __future__ import annotations

import math

import numpy as np

from ._kernels import AVAILABLE, FASTMATH, exp_f32, log_f32, numba

__all__ = ["AVAILABLE", "exp_f32", "log_f32", "llr_fast", "llr_fast_jit", "new_scratch",
           "prepare"]

_FASTMATH = FASTMATH

_ROWS = 4
"""Rows (sector × bearing point) per block of the product; the block is written out."""

_TAPS = 3
"""Taps (beam × bin) per pass of the product; the pass is written out."""

_LANES = 8
"""Ring padding: one float32 AVX vector."""

_BIG_SHIFT = 40.0
"""Above this window maximum M the denominator is taken as M + ln π + ln(e^−M/π + others)
rather than ln(1 + π e^M·others), so that no factor overflows float32."""


def llr_fast(intensity, out, g, const, gather, inv_background, ring_params, x, taps, ell, rel,
             cells, rings, n_p, log_q, log_pi, limit):
    """Per-cell LLR of one ping into ``out``; see MeasurementModel.llr_from_intensity.

    ``intensity`` is the ping's linear intensity (n_beams, n_bins), µPa²;
    ``out`` receives the LLR, shape (n_sectors, n_rings), nats.  All the other
    arguments come from :func:`prepare` (``x`` to ``rings`` are scratch); the
    call allocates nothing.
    """
    n_sectors, n_rings = out.shape
    n_u, n_rows, n_taps, n_pad = g.shape
    n_bins = intensity.shape[1]
    for b in range(intensity.shape[0]):
        for k in range(n_bins):
            x[b * n_bins + k] = intensity[b, k] * inv_background[b * n_bins + k]
    for u in range(n_u):
        for t in range(n_taps):
            for n in range(n_pad):
                taps[u, t, n] = x[gather[u, t, n]]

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

    # Λ = peak + ln Σ_q e^{ℓ_q − peak} − ln Q; the exponentials in one flat float32 pass
    peak = cells[0]
    total = cells[1]
    scaled = cells[2]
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
        floor[n] = exp_f32(np.float32(-ring_max[n + 1]))
    for s in range(n_sectors):
        for n in range(n_pad):
            scaled[s, n] = max(
                total[s, n] * exp_f32(np.float32(peak[s, n] - log_q - ring_max[n + 1])), floor[n])
    for s in range(n_sectors):
        for n in range(n_pad):
            ring_sum[n + 1] += scaled[s, n] * valid[n]

    # others = Σ_{k≠c} e^{P_k − M} − (|W| − 1)·e^{−M} over the window's shift M, and
    # LLR = Λ − ln(1 + π e^M·others) = peak − a + ln(total / max(b + c·others, b)), with
    # a, b, c per ring chosen so that nothing overflows float32.  One array written per
    # loop: more would exceed the compiler's budget of run-time aliasing checks.
    shift = rings[3]
    e_minus = rings[4]
    a = rings[5]
    b = rings[6]
    b_window = rings[7]
    c_here = rings[8]
    n_window_others = ring_params[0]
    informative = ring_params[1]
    pi = math.exp(log_pi)
    for n in range(n_rings):
        shift[n] = max(max(ring_max[n], ring_max[n + 1]), ring_max[n + 2])
    for n in range(n_rings):
        e_minus[n] = exp_f32(np.float32(-shift[n]))
    for n in range(n_rings):
        a[n] = log_q + (shift[n] + log_pi if shift[n] > _BIG_SHIFT else 0.0)
    for n in range(n_rings):
        b[n] = e_minus[n] / pi if shift[n] > _BIG_SHIFT else 1.0
    for n in range(n_rings):
        c = 1.0 if shift[n] > _BIG_SHIFT else pi / e_minus[n]
        c_here[n] = c * exp_f32(np.float32(ring_max[n + 1] - shift[n]))
    for n in range(n_rings):
        c = 1.0 if shift[n] > _BIG_SHIFT else pi / e_minus[n]
        window = (ring_sum[n] * exp_f32(np.float32(ring_max[n] - shift[n]))
                  + ring_sum[n + 1] * exp_f32(np.float32(ring_max[n + 1] - shift[n]))
                  + ring_sum[n + 2] * exp_f32(np.float32(ring_max[n + 2] - shift[n])))
        b_window[n] = b[n] + c * (window - n_window_others[n] * e_minus[n])
    for s in range(n_sectors):
        for n in range(n_rings):
            denom = max(b_window[n] - c_here[n] * scaled[s, n], b[n])
            value = (peak[s, n] - a[n]) + log_f32(np.float32(total[s, n] / denom))
            out[s, n] = min(max(value, -limit), limit)
    for s in range(n_sectors):
        for n in range(n_rings):
            out[s, n] *= informative[n]


def prepare(model, limit: float) -> tuple:
    """The arguments of :func:`llr_fast` after (intensity, out), built once per model.

    ``model`` is a :class:`~fewbeam.mapping.measurement.MeasurementModel`,
    ``limit`` its ``LLR_LIMIT``.

    Rows (sector × bearing point) are padded to a multiple of four, taps to a
    multiple of three and rings to a multiple of eight, with zero weights and
    gathers of bin 0, so the blocked loops need no remainders; the window sums
    see the padded rings as absent.
    """
    n_sectors, n_p, n_u = model._shape
    g = model._g
    n_taps, n_rings = g.shape[1], g.shape[2]
    n_rows = n_sectors * n_p
    rows_pad = -(-n_rows // _ROWS) * _ROWS
    taps_pad = -(-n_taps // _TAPS) * _TAPS
    n_pad = -(-n_rings // _LANES) * _LANES
    # the model's rows are (s·P + p)·U + u; here they are [u, s·P + p]
    g_fast = np.zeros((n_u, rows_pad, taps_pad, n_pad))
    g_fast[:, :n_rows, :n_taps, :n_rings] = (g.reshape(n_rows, n_u, n_taps, n_rings)
                                             .transpose(1, 0, 2, 3))
    const = np.zeros((n_u, rows_pad, n_pad))
    const[:, :n_rows, :n_rings] = (model._const.reshape(n_sectors, n_p, n_u, n_rings)
                                   .transpose(2, 0, 1, 3).reshape(n_u, n_rows, n_rings))
    gather = np.zeros((n_u, taps_pad, n_pad), dtype=np.intp)
    gather[:, :n_taps, :n_rings] = model._gather
    ring_params = np.zeros((3, n_pad))
    ring_params[0, :n_rings] = model._n_window_others
    ring_params[1, :n_rings] = model._informative_mask
    ring_params[2, :n_rings] = 1.0
    scratch = (np.empty(model._inv_background_flat.size), np.empty((n_u, taps_pad, n_pad)),
               np.empty((n_u, rows_pad, n_pad)),
               np.empty((n_sectors, n_p * n_u, n_pad), dtype=np.float32),
               np.empty((3, n_sectors, n_pad)), np.empty((9, n_pad + 2)))
    return (g_fast, const, gather, model._inv_background_flat, ring_params, *scratch, n_p,
            model._log_q, model._log_pi, float(limit))


_SCRATCH = slice(5, 11)
"""Where the scratch arrays sit in :func:`prepare`'s tuple."""


def new_scratch(arguments: tuple) -> tuple:
    """:func:`prepare`'s tuple with scratch arrays of its own, for a second concurrent user."""
    own = tuple(np.empty_like(a) for a in arguments[_SCRATCH])
    return arguments[:_SCRATCH.start] + own + arguments[_SCRATCH.stop:]


llr_fast_jit = (None if numba is None else numba.njit(
    cache=True, fastmath=_FASTMATH, nogil=True, error_model="numpy")(llr_fast))
"""Compiled :func:`llr_fast` (None without numba or with FEWBEAM_PURE_NUMPY set)."""
