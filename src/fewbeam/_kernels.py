"""Optional compiled kernels for the per-ping hot paths.

The pure-NumPy implementations in :mod:`fewbeam.sonar` and
:mod:`fewbeam.mapping` are the reference; a NumPy call costs microseconds of
overhead, and a ping or an onboard step is ~25 small calls.  When `numba` is
installed (``pip install "fewbeam[fast]"``) the functions here fuse each hot
path into one compiled loop that computes the same quantities in the same
order; the tests run both paths and compare them.  Set the environment
variable ``FEWBEAM_PURE_NUMPY=1`` to force the NumPy path.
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


def _jit(fn, *, fastmath=False, cache=True):
    if numba is None:
        return None
    return numba.njit(cache=cache, fastmath=fastmath, nogil=True)(fn)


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
