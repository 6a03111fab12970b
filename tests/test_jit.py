"""fewbeam.jit.Kernel: a compiled function its callers reach through its address, not a copy."""

from __future__ import annotations

import io
import pickle
import time

import numba
import numpy as np

from fewbeam.jit import Kernel, compilation_notice


@numba.njit
def _scale_into(out, x, factor):
    for i in range(x.size):
        out[i] = factor * x[i]


@numba.njit
def _through(kernel, out, x):
    kernel(out, x, 3.0)
    out[0] += 1.0


@numba.njit
def _direct(out, x):
    _scale_into(out, x, 3.0)
    out[0] += 1.0


def _multiplies(ir: str) -> bool:
    """Whether the module multiplies floats: only the kernel does."""
    return any(" fmul " in line for line in ir.splitlines())


def test_a_kernel_gives_what_a_direct_call_gives():
    x = np.arange(5.0)
    kernel = Kernel.of(_scale_into, x, x, 1.0)
    out, ref = np.zeros(5), np.zeros(5)
    _through(kernel, out, x)
    _direct(ref, x)
    np.testing.assert_array_equal(out, ref)
    np.testing.assert_array_equal(out, [1.0, 3.0, 6.0, 9.0, 12.0])


def test_its_caller_holds_a_call_not_the_kernels_code():
    """The point of a Kernel: the caller's module does not define the kernel, so the first
    run does not optimise the kernel again in every caller (a direct call does)."""
    x = np.arange(5.0)
    kernel = Kernel.of(_scale_into, x, x, 1.0)
    out = np.zeros(5)
    _through(kernel, out, x)
    _direct(out, x)
    through = _through.inspect_llvm(_through.signatures[0])
    direct = _direct.inspect_llvm(_direct.signatures[0])
    assert _multiplies(direct)                  # the control: a direct call links it in
    assert not _multiplies(through)


def test_a_kernel_is_typed_as_a_first_class_function_of_its_signature():
    x = np.arange(3.0)
    kernel = Kernel.of(_scale_into, x, x, 1.0)
    typ = numba.typeof(kernel)
    assert isinstance(typ, numba.types.FunctionType)
    assert typ.signature == numba.types.none(numba.typeof(x), numba.typeof(x), numba.float64)
    assert "_scale_into" in repr(kernel)


def test_a_pickled_kernel_finds_its_address_again():
    x = np.arange(4.0)
    kernel = pickle.loads(pickle.dumps(Kernel.of(_scale_into, x, x, 1.0)))
    out = np.zeros(4)
    _through(kernel, out, x)
    np.testing.assert_array_equal(out, [1.0, 3.0, 6.0, 9.0])
    kernel(out, x, 2.0)                         # and from Python, the dispatcher itself
    np.testing.assert_array_equal(out, [0.0, 2.0, 4.0, 6.0])


def test_the_compilation_notice_is_silent_when_the_block_is_quick():
    stream, called = io.StringIO(), []
    with compilation_notice(stream, after_s=0.5, on_compiling=lambda: called.append(1)):
        pass
    assert stream.getvalue() == "" and called == []


def test_the_compilation_notice_says_so_once_a_block_takes_long_and_calls_back_once():
    stream, called = io.StringIO(), []
    with compilation_notice(stream, after_s=0.01, every_s=0.05, expected_s=35,
                            on_compiling=lambda: called.append(1)):
        time.sleep(0.2)
    text = stream.getvalue()
    assert "compiling fewbeam's kernels" in text and "about 35 s" in text
    assert "still compiling" in text and "compiled in" in text
    assert called == [1]


def test_a_jit_function_knows_whether_it_has_an_on_disk_cache():
    from fewbeam.episode import episode_loop
    from fewbeam.jit import cached_on_disk, jit

    assert cached_on_disk(episode_loop)             # the package's own: cached (or its user's)
    assert not cached_on_disk(jit(cache=False)(lambda x: x))
