"""Unit normals for the sensors' noise blocks, compiled: numpy's own numbers, drawn about twice as fast.

A sensor's noise comes from its own `numpy.random.Generator` (sitl/sensors/models.py `_Normals`), which
`default_rng` backs with PCG64. `fill_normals(rng, out)` gives exactly what `rng.standard_normal(out=out)`
would give and leaves the generator where numpy would leave it:

- **PCG64** (O'Neill's permuted congruential generator, 128-bit LCG state with the XSL-RR output, as numpy's
  pcg64.h): the generator's live state words are read and written in place through a view of its C struct
  (`_pcg64_words`), and the 128-bit multiply runs as one native LLVM i128 operation (`_pcg_step`), so no call
  through the bit generator's function pointer is made per draw.
- **numpy's 256-layer ziggurat** (`random_standard_normal` in numpy's distributions.c, the tables numba ships
  for its own port): the wedge and tail rejections taken with the same draws in the same order.

The struct's layout is checked once against the generator's `state` dict (`_LAYOUT_OK`); where it differs (a
numpy built with emulated 128-bit maths stores the words high first) or the bit generator is not PCG64, the
draw falls back to numba's port of the ziggurat over the bit generator's function pointers, the same numbers
at about twice the cost. tests/test_flight_kernel_sensing.py holds both to numpy's bits and final state.
"""

from __future__ import annotations

import ctypes

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic
from numba.np.random._constants import fi_double, ki_double, wi_double, ziggurat_nor_inv_r, ziggurat_nor_r

from autopilot.compiled_cache import track

_MULT_128 = (2549297995355413924 << 64) | 4865540595714422341  # PCG's default 128-bit multiplier
_U64 = types.uint64


@intrinsic
def _pcg_step(typingctx, hi, lo, inc_hi, inc_lo):
    """The LCG's step, state * multiplier + increment mod 2**128, on 64-bit halves: returns (high, low)."""
    sig = types.UniTuple(_U64, 2)(_U64, _U64, _U64, _U64)

    def codegen(context, builder, signature, args):
        i128, i64 = ir.IntType(128), ir.IntType(64)
        shift = ir.Constant(i128, 64)

        def join(h, lo_):
            return builder.or_(builder.shl(builder.zext(h, i128), shift), builder.zext(lo_, i128))

        s = builder.add(builder.mul(join(args[0], args[1]), ir.Constant(i128, _MULT_128)), join(args[2], args[3]))
        return context.make_tuple(builder, signature.return_type,
                                  [builder.trunc(builder.lshr(s, shift), i64), builder.trunc(s, i64)])

    return sig, codegen


@njit(cache=True, inline="always")
def _next_uint64(st):
    """pcg64_next64: step the state (st: low, high, increment low, increment high), then XSL-RR."""
    h, lo = _pcg_step(st[1], st[0], st[3], st[2])
    st[0], st[1] = lo, h
    v = h ^ lo
    rot = h >> np.uint64(58)
    return (v >> rot) | (v << ((np.uint64(64) - rot) & np.uint64(63)))


@njit(cache=True, inline="always")
def _next_double(st):
    return np.float64(_next_uint64(st) >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@njit(cache=True)
def _rejected(st, idx, rabs, x):
    """The ziggurat's rare branches: the tail beyond layer 0, or the wedge test; NaN when the draw is rejected
    (the caller then draws again)."""
    if idx == 0:
        while True:
            xx = -ziggurat_nor_inv_r * np.log1p(-_next_double(st))
            yy = -np.log1p(-_next_double(st))
            if yy + yy > xx * xx:
                return -(ziggurat_nor_r + xx) if (rabs >> np.uint64(8)) & np.uint64(1) else ziggurat_nor_r + xx
    if (fi_double[idx - 1] - fi_double[idx]) * _next_double(st) + fi_double[idx] < np.exp(-0.5 * x * x):
        return x
    return np.nan


@njit(cache=True, nogil=True)
def _fill_pcg64(st, flat):
    """flat[i] = numpy's random_standard_normal, one after the other, over the PCG64 state words st."""
    for i in range(flat.shape[0]):
        while True:
            r = _next_uint64(st)
            idx = r & np.uint64(0xFF)
            r >>= np.uint64(8)
            rabs = (r >> np.uint64(1)) & np.uint64(0x000FFFFFFFFFFFFF)
            x = np.float64(rabs) * wi_double[idx]
            x = -x if r & np.uint64(1) else x
            if rabs < ki_double[idx]:
                break
            x = _rejected(st, idx, rabs, x)
            if x == x:
                break
        flat[i] = x


@njit(cache=True, nogil=True)
def _fill_generator(rng, flat):
    """The same draws through numba's port over the bit generator's function pointers (any bit generator)."""
    for i in range(flat.shape[0]):
        flat[i] = rng.standard_normal()


def _words(rng: np.random.Generator) -> np.ndarray:
    """The four uint64 words of a PCG64's live state (its C struct points to them), as a view: no copy."""
    p = ctypes.cast(rng.bit_generator.ctypes.state, ctypes.POINTER(ctypes.c_void_p))[0]
    return np.ctypeslib.as_array((ctypes.c_uint64 * 4).from_address(p))


def _layout_ok() -> bool:
    """Whether this numpy keeps PCG64's state as (low, high, increment low, increment high) words."""
    probe = np.random.default_rng(0x5EED)
    if type(probe.bit_generator) is not np.random.PCG64:
        return False
    s, m = probe.bit_generator.state["state"], (1 << 64) - 1
    return [int(w) for w in _words(probe)] == [s["state"] & m, s["state"] >> 64, s["inc"] & m, s["inc"] >> 64]


_LAYOUT_OK = _layout_ok()


def fill_normals(rng: np.random.Generator, out: np.ndarray) -> None:
    """out (C-contiguous float64) filled row after row with unit normals from rng: the numbers, and the
    generator's state after, of `rng.standard_normal(out=out)`."""
    if not out.flags.c_contiguous or out.dtype != np.float64:
        raise ValueError("fill_normals: out must be a C-contiguous float64 array")
    flat = out.reshape(-1)
    if _LAYOUT_OK and type(rng.bit_generator) is np.random.PCG64:
        _fill_pcg64(_words(rng), flat)  # (rng stays referenced by the caller while its words are written)
    else:
        _fill_generator(rng, flat)


# numba's cache stamp: this file (the tables and constants it reads are numba's own, fixed by its version)
track(globals())
