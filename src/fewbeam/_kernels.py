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

Every cached kernel and every helper it inlines live in this one file
(see :func:`_jit`).
"""

from __future__ import annotations

import math
import os

import numpy as np

try:  # pragma: no cover - depends on the environment
    if os.environ.get("FEWBEAM_PURE_NUMPY", "") not in ("", "0"):
        raise ImportError("disabled by FEWBEAM_PURE_NUMPY")
    import numba
except ImportError:  # pragma: no cover
    numba = None

AVAILABLE = numba is not None
"""Whether the compiled kernels are in use."""


FASTMATH = {"nnan", "ninf", "nsz", "arcp", "contract", "afn"}
"""fastmath without ``reassoc``: reassociation would fold the two-constant
range reductions of :func:`exp_f32` and :func:`log_f32` into one and lose digits."""


def _jit(fn, *, fastmath=False, cache=True, error_model="python"):
    """numba.njit, cached on disk where a cache location is writable, else compiled per process.

    numba invalidates a cached function only when *its own* source file
    changes, so every cached kernel and every helper it inlines live in this
    file.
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
def exp_f32(x):
    """e^x of a float32 ``x`` clamped to [−80, 80], relative error < 2e-7.

    Cody–Waite reduction x = k ln2 + r, |r| ≤ ln2/2, with k rounded by the
    1.5·2^23 trick so that its bits give 2^k by one shift; e^r is a degree-6
    minimax polynomial (4e-9).
    """
    x = min(max(x, np.float32(-80.0)), np.float32(80.0))
    t = x * np.float32(1.4426950408889634) + np.float32(12583039.0)   # 1.5·2^23 + 127
    k = t - np.float32(12583039.0)
    r = x - k * np.float32(0.693359375)
    r = r + k * np.float32(2.12194440e-4)                             # ln2 = 0.693359375 − 2.12e-4
    q = ((((np.float32(0.00138797) * r + np.float32(0.00836873)) * r
           + np.float32(0.04166723)) * r + np.float32(0.16666521)) * r
         + np.float32(0.49999998))
    scale = np.int32(np.float32(t).view(np.int32) << 23).view(np.float32)   # k + 127 → 2^k
    return (q * (r * r) + r + np.float32(1.0)) * scale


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
    p = ((((((((np.float32(7.0376836292e-2) * x - np.float32(1.1514610310e-1)) * x
               + np.float32(1.1676998740e-1)) * x - np.float32(1.2420140846e-1)) * x
             + np.float32(1.4249322787e-1)) * x - np.float32(1.6668057665e-1)) * x
           + np.float32(2.0000714765e-1)) * x - np.float32(2.4999993993e-1)) * x
         + np.float32(3.3333331174e-1))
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
# away across rings i−1..i+1, clamp, informative mask) about three times faster
# than a straightforward compiled loop over the same layout (three-beam preset
# on this 2-core Zen 1: ~39 µs instead of ~110 µs per call from Python):
#
# * layouts built once by :func:`prepare_llr`, padded so that every inner loop runs
#   along contiguous rings with no remainder;
# * branch-free float32 ``exp`` and ``log`` (:func:`exp_f32`, :func:`log_f32`)
#   that the compiler inlines and vectorizes, where the library calls stay scalar;
# * the explaining-away denominator and Λ's logarithm merged into one logarithm
#   per cell, with per-ring factors;
# * loops that write one array each: LLVM vectorizes a loop only if its run-time
#   aliasing checks stay within budget (numba cannot mark arrays ``noalias``),
#   and ``error_model="numpy"`` so that a division does not add a branch.
#
# The products accumulate in float64 as in the reference: float32 weights or
# sums lose ~1e-3 where a strong echo meets weights close to one.  They are
# now the largest cost (~10 µs, bound by loads on Zen 1).  Every exponential
# is of an argument clamped to ±80, where the reference would underflow to
# zero or overflow; that changes only values whose magnitude is beyond ~75
# and which the ±``LLR_LIMIT`` clamp (50) maps to the same output.

_ROWS = 4
"""Rows (sector × bearing point) per block of the product; the block is written out."""

_TAPS = 3
"""Taps (beam × bin) per pass of the product; the pass is written out."""

_LANES = 8
"""Ring padding: one float32 AVX vector."""

_BIG_SHIFT = 40.0
"""Above this window maximum M the denominator is taken as M + ln π + ln(e^−M/π + others)
rather than ln(1 + π e^M·others), so that no factor overflows float32."""


def _llr(intensity, out, g, const, gather, inv_background, ring_params, x, taps, ell, rel,
             cells, rings, n_p, log_q, log_pi, limit):
    """Per-cell LLR of one ping into ``out``; see MeasurementModel.llr_from_intensity.

    ``intensity`` is the ping's linear intensity (n_beams, n_bins), µPa²;
    ``out`` receives the LLR, shape (n_sectors, n_rings), nats.  All the other
    arguments come from :func:`prepare_llr` (``x`` to ``rings`` are scratch); the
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


def prepare_llr(model, limit: float) -> tuple:
    """The arguments of :func:`_llr` after (intensity, out), built once per model.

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
"""Where the scratch arrays sit in :func:`prepare_llr`'s tuple."""


def new_llr_scratch(arguments: tuple) -> tuple:
    """:func:`prepare_llr`'s tuple with scratch arrays of its own, for a second concurrent user."""
    own = tuple(np.empty_like(a) for a in arguments[_SCRATCH])
    return arguments[:_SCRATCH.start] + own + arguments[_SCRATCH.stop:]


log_likelihood_ratio = _jit(_llr, fastmath=FASTMATH, error_model="numpy")
"""Compiled :func:`_llr` (None without numba or with FEWBEAM_PURE_NUMPY set); call as
``log_likelihood_ratio(intensity, out, *prepare_llr(model, limit))``."""


def _bayes_update(belief, llr, limit, scratch, out):
    """Log-odds update with clamping, into ``out``; see fewbeam.mapping.update.bayes_update.

    In odds: o' = clamp(o·e^{LLR}, e^{−L}, e^{L}), p' = o'/(1 + o'), which is
    logit p' = clamp(logit p + LLR, −L, L) with one exponential per cell.
    ``out`` may be ``belief``; ``scratch`` (same shape) must be neither.  The
    exponentials are taken in float32 (:func:`exp_f32`, relative error < 2e-7
    on the odds, against ~1e-16 for a float64 exp at three times the cost) in
    a first pass of their own: that loop and the arithmetic loop each
    vectorise, the fused loop does not.
    """
    flat_b = belief.ravel()
    flat_l = llr.ravel()
    flat_o = out.ravel()
    gain = scratch.ravel()
    lo = 1.0 / (1.0 + math.exp(limit))
    hi = 1.0 / (1.0 + math.exp(-limit))
    odds_lo = math.exp(-limit)
    odds_hi = math.exp(limit)
    for i in range(flat_b.size):
        gain[i] = exp_f32(np.float32(min(max(flat_l[i], -2.0 * limit), 2.0 * limit)))
    for i in range(flat_b.size):
        p = min(max(flat_b[i], lo), hi)
        odds = min(max(p / (1.0 - p) * gain[i], odds_lo), odds_hi)
        flat_o[i] = odds / (1.0 + odds)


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
        for w in range(width):
            shift = offset[p] + w
            lo, hi = max(0, -shift), min(n, n - shift)
            a, band, source = acc[lo:hi], bands[p, w, lo:hi], row[lo + shift:hi + shift]
            for i in range(hi - lo):
                a[i] += band[i] * source[i]
    for d in range(n_sectors):
        row = out[d]
        row[:] = prior_entering[d]
        for s in range(n_sectors):
            r = rotation[d, s]
            if r != 0.0:
                moved = scratch[s]
                for i in range(n):
                    row[i] += r * moved[i]


echo_intensity = _jit(_echo_intensity)
bayes_update = _jit(_bayes_update, fastmath=FASTMATH)
csr_predict = _jit(_csr_predict)
factored_predict = _jit(_factored_predict)
