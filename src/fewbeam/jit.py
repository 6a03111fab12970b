"""Compilation: how fewbeam's per-ping logic is compiled and cached, and its float32 math.

fewbeam writes the per-ping logic once — the ping, the measurement and Bayes
updates, the predict, the decision, the vehicle step, the episode loop — as
numba functions in the module of the layer it belongs to (``sonar``,
``mapping``, ``avoidance``, ``vehicle``, ``onboard``, ``episode``).  This
module is what they share:

* :func:`jit` and :func:`inline`, the two ways a function is compiled;
* the on-disk cache: numba stamps a cached function with *its own* source
  file only, so an edit to a kernel it calls in another module would leave it
  stale.  fewbeam's locators (:class:`_Stamped`) stamp every fewbeam function
  with the digest of all of :data:`COMPILED_SOURCES` instead: any edit to any
  of them recompiles everything, and nothing is ever stale;
* branch-free float32 ``exp`` and ``log`` that LLVM inlines and vectorises
  (the library calls stay scalar), for the measurement and Bayes passes.

The first run on a machine compiles everything (tens of seconds, see
:func:`warm_up`); later processes load the cache.
"""

from __future__ import annotations

import contextlib
import hashlib
import sys
import threading
import time
import warnings
from pathlib import Path

import llvmlite.binding
import numba
import numba.core.caching
import numba.experimental.function_type  # (registers the typing of Kernel)
import numpy as np

PACKAGE_DIR = Path(__file__).resolve().parent

COMPILED_SOURCES = ("jit.py", "sonar.py", "mapping/llr.py", "mapping/motion.py",
                    "mapping/update.py", "avoidance.py", "vehicle.py", "onboard.py",
                    "episode.py")
"""Every module (relative to the package) that defines compiled functions; their joint
digest stamps the on-disk cache (a test checks that the list is complete)."""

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

llvmlite.binding.set_option("fewbeam", f"-runtime-memory-check-threshold={ALIAS_CHECKS}")
llvmlite.binding.set_option("fewbeam", f"-vectorize-memory-check-threshold={ALIAS_CHECKS}")

FASTMATH = {"nnan", "ninf", "nsz", "arcp", "contract", "afn"}
"""fastmath without ``reassoc``: reassociation would fold the two-constant
range reductions of :func:`exp_f32` and :func:`log_f32` into one and lose digits."""


def _sources_digest() -> str:
    digest = hashlib.sha256()
    for name in COMPILED_SOURCES:
        digest.update(name.encode())
        digest.update((PACKAGE_DIR / name).read_bytes())
    return digest.hexdigest()


SOURCES_DIGEST = _sources_digest()
"""Digest of :data:`COMPILED_SOURCES` as they are on disk: the stamp of every cached function."""


class _Stamped:
    """A numba cache locator for fewbeam's functions only, stamped with :data:`SOURCES_DIGEST`."""

    def get_source_stamp(self):
        return SOURCES_DIGEST

    @classmethod
    def from_function(cls, py_func, py_file):
        if not Path(py_file).resolve().is_relative_to(PACKAGE_DIR):
            return None
        return super().from_function(py_func, py_file)


class _UserProvidedSourcesLocator(_Stamped, numba.core.caching.UserProvidedCacheLocator):
    """In ``NUMBA_CACHE_DIR`` when it is set."""


class _InTreeSourcesLocator(_Stamped, numba.core.caching.InTreeCacheLocator):
    """In ``__pycache__`` beside the module."""


class _UserWideSourcesLocator(_Stamped, numba.core.caching.UserWideCacheLocator):
    """In the user's cache directory, where the package's is read-only."""


for _locator in (_UserWideSourcesLocator, _InTreeSourcesLocator, _UserProvidedSourcesLocator):
    if _locator not in numba.core.caching.CacheImpl._locator_classes:     # first in this order
        numba.core.caching.CacheImpl._locator_classes.insert(0, _locator)


FIRST_RUN_S = 50
"""About how long the first run on a machine of one core compiles: 47 s for the episode loop
with an empty cache when one process compiles it all (``warm_up`` pinned to one core of this
2-core AMD EPYC machine, 2026-12-25, against 55 s for b8312e5 beside it, whose LLR was one
kernel; 45–53 s on 2026-12-24, three runs).  The loop calls the ping, the predict and the
two halves of its layout's LLR through their addresses (:class:`Kernel`,
``llr.llr_kernels``), so that no callee is optimised again inside its caller: a process that
compiled the LLR as one kernel took 40 s, one that compiles a half 14–15 s (the cell stage)
and 18 s (the explanation), about 3 s of each the import and set-up (empty caches,
2026-12-25)."""

FIRST_RUN_PARALLEL_S = 35
"""The same with two cores or more, where ``warm_up`` compiles the LLR's two halves in two
more processes meanwhile: 27–37 s on this machine (eight runs, 2026-12-25; b8312e5, which
compiled the LLR in one helper, 35–43 s in the same hour)."""


@contextlib.contextmanager
def compilation_notice(stream=None, *, after_s: float = 2.0, every_s: float = 8.0,
                       on_compiling=None, expected_s: float = FIRST_RUN_S):
    """Say what is happening while a call compiles fewbeam's kernels (the first run only).

    Prints nothing if the block ends within ``after_s`` (the kernels came from
    the on-disk cache); otherwise a line saying that it compiles, and another
    every ``every_s`` seconds until it is done.  ``on_compiling``, if given, is
    called (from another thread) when the first line is printed: the block is
    compiling, not loading the cache.  ``expected_s`` is the time the first line announces.
    """
    stream = sys.stderr if stream is None else stream
    done = threading.Event()
    start = time.perf_counter()
    said = []

    def watch():
        if done.wait(after_s):
            return
        said.append(True)
        if on_compiling is not None:
            on_compiling()
        print(f"compiling fewbeam's kernels (first run on this machine only, about "
              f"{expected_s:.0f} s; later runs load them from the cache) ...", file=stream,
              flush=True)
        while not done.wait(every_s):
            print(f"  ... still compiling ({time.perf_counter() - start:.0f} s)", file=stream,
                  flush=True)

    watcher = threading.Thread(target=watch, daemon=True)
    watcher.start()
    try:
        yield
    finally:
        done.set()
        watcher.join()
        if said:
            print(f"  compiled in {time.perf_counter() - start:.0f} s", file=stream, flush=True)


def jit(fn=None, *, fastmath=False, error_model="python", cache=True):
    """``numba.njit`` with fewbeam's cache; usable as ``@jit`` or ``@jit(fastmath=…)``.

    ``cache=False`` compiles in every process (for code outside the package's
    files, such as a user's policy); a read-only install falls back to the
    user's cache directory, and to no cache when neither is writable.
    """
    def wrap(f):
        options = dict(fastmath=fastmath, nogil=True, error_model=error_model)
        if cache:
            try:
                dispatcher = numba.njit(cache=True, **options)(f)
            except RuntimeError:        # "cannot cache ...: no locator available"
                pass
            else:
                _ON_DISK.add(dispatcher)
                return dispatcher
        return numba.njit(**options)(f)
    return wrap if fn is None else wrap(fn)


_ON_DISK = set()
"""The :func:`jit` functions that found a writable cache directory."""


def cached_on_disk(dispatcher) -> bool:
    """Whether ``dispatcher`` (a :func:`jit` function) keeps what it compiles in an on-disk
    cache that other processes read."""
    return dispatcher in _ON_DISK


def inline(fn):
    """Callable as is from Python, and inlined (as numba IR) into the compiled functions that
    call it: for small helpers only, since the IR is retyped at every call site (and again in
    each function the caller is inlined into).
    """
    return numba.extending.register_jitable(inline="always")(fn)


def helper(fn=None, *, fastmath=False, error_model="python"):
    """Callable as is from Python, and compiled once per signature for the functions that call
    it (LLVM inlines it there).  For the large parts of a kernel: inlining them as numba IR
    would retype them at every call site, which took most of the first run's compilation.
    Give the flags of the kernels that call it, so that the arithmetic is the same."""
    def wrap(f):
        return numba.extending.register_jitable(fastmath=fastmath, error_model=error_model)(f)
    return wrap if fn is None else wrap(fn)


class Kernel(numba.core.types.WrapperAddressProtocol):
    """A compiled function that other compiled functions call through its address.

    numba links every compiled callee into its caller's module and optimises
    the whole module again, so each level of a call chain (the LLR kernel in
    the onboard update in the episode loop, in a benchmark's loop, in the
    onboard jitclass) paid for the kernels below it once more on the first
    run.  A ``Kernel`` passed as an argument is typed as a first-class
    function of one signature: its caller holds an indirect call, and the
    kernel is compiled, optimised and cached once, by its own dispatcher.
    For the large kernels only, where a call costs nothing beside the work
    (an indirect call is never inlined), and for kernels that raise nothing:
    numba's C wrapper prints an exception and returns.

    Pass it as an argument of its own, not inside a named tuple or a tuple:
    numba types a tuple of arrays from Python by a fast fingerprint, and an
    object inside one sends the whole tuple to the typing in Python (0.5 ms
    for an onboard model, measured), and a tuple of kernels is unified anew
    at every call (60 µs for three, against 18 µs as three arguments).

    ``dispatcher`` is a :func:`jit` function, ``signature`` a numba signature
    (:meth:`of` builds it from example arguments).
    """

    def __init__(self, dispatcher, signature):
        self.dispatcher = dispatcher
        self._signature = signature
        self.numba_type = numba.types.FunctionType(signature)
        self._address = None

    @classmethod
    def of(cls, dispatcher, *args) -> Kernel:
        """The kernel of ``dispatcher`` for arguments typed like ``args``, returning nothing."""
        return cls(dispatcher, numba.types.none(*(numba.typeof(a) for a in args)))

    def signature(self):
        return self._signature

    def __wrapper_address__(self):
        if self._address is None:       # compiles, or loads from the on-disk cache, once
            self.dispatcher.compile(self._signature.args)
            result = self.dispatcher.overloads[self._signature.args]
            self._address = result.library.get_pointer_to_function(
                result.fndesc.llvm_cfunc_wrapper_name)
        return self._address

    def __call__(self, *args):
        return self.dispatcher(*args)

    def __reduce__(self):               # (an address is only good in the process it is from)
        return Kernel, (self.dispatcher, self._signature)

    def __repr__(self):
        return f"Kernel({self.dispatcher.py_func.__qualname__}, {self._signature})"


warnings.filterwarnings("ignore", "First-class function type feature is experimental",
                        numba.core.errors.NumbaExperimentalFeatureWarning)
"""numba calls first-class functions experimental (since 0.49, 2020); fewbeam relies on what
tests/test_jit.py checks of them: the same results, called through the address, picklable."""


@numba.extending.typeof_impl.register(Kernel)
def _typeof_kernel(val, c):
    return val.numba_type               # (built once: a signature of named tuples is slow to type)


@inline
def copy_into(dst, src):
    """``dst[...] = src`` for C-contiguous arrays of the same size, as a loop: numba's slice
    assignment compiles a formatted shape-mismatch message (string code) at every site, which
    cost seconds of the first run's compilation."""
    d = dst.reshape(dst.size)
    s = src.reshape(src.size)
    if d.size != s.size:
        raise ValueError("copy_into: arrays of different sizes")
    for i in range(d.size):
        d[i] = s[i]


# --------------------------------------------------------------------------- float32 math


@helper(fastmath=FASTMATH, error_model="numpy")
def exp_reduced_f32(r, t):
    """e^r · 2^k for the reduced argument |r| ≤ ln2/2 and t = x·log2(e) + 1.5·2^23 + 127,
    whose low bits hold k + 127: e^r = 1 + r + r²·q(r), q a cubic fitted for
    relative error (3.7e-7 as evaluated in float32, a few float32 ulps; a quartic
    would give 7e-9, which float32 cannot hold)."""
    q = (((np.float32(0.008186302) * r + np.float32(0.041840017)) * r
          + np.float32(0.16668347)) * r + np.float32(0.49999693))
    scale = np.int32(np.float32(t).view(np.int32) << 23).view(np.float32)   # k + 127 → 2^k
    return (q * (r * r) + r + np.float32(1.0)) * scale


@helper(fastmath=FASTMATH, error_model="numpy")
def exp_f32(x):
    """e^x of a float32 ``x`` clamped to [−80, 80], relative error < 4e-7.

    Cody–Waite reduction x = k ln2 + r, |r| ≤ ln2/2, with k rounded by the
    1.5·2^23 trick so that its bits give 2^k by one shift; e^r by
    :func:`exp_reduced_f32`.
    """
    x = min(max(x, np.float32(-80.0)), np.float32(80.0))
    t = x * np.float32(1.4426950408889634) + np.float32(12583039.0)   # 1.5·2^23 + 127
    k = t - np.float32(12583039.0)
    r = x - k * np.float32(0.693359375)
    r = r + k * np.float32(2.12194440e-4)                             # ln2 = 0.693359375 − 2.12e-4
    return exp_reduced_f32(r, t)


@helper(fastmath=FASTMATH, error_model="numpy")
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
    return exp_reduced_f32(r, t)


@helper(fastmath=FASTMATH, error_model="numpy")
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
