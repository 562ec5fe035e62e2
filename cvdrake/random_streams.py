"""Drake's Gaussian `RandomSource` streams reproduced bit for bit in numba, so a batch of
runs draws each run's noise without a Drake diagram per run.

What Drake does (`systems/primitives/random_source.cc`, `common/random.h`, built with
libstdc++ as the Linux wheels are):

* a source holds one `std::mt19937` seeded with its seed and one
  `std::normal_distribution<double>` (Marsaglia's polar method: each accepted pair gives
  y * mult now and caches x * mult for the next draw), shared by all its entries; every
  update draws its n entries in order, so a pair may span two updates;
* `System::SetRandomContext(context, RandomGenerator(seed))` hands the sources of a
  diagram, in the order they were added (depth first), one 32-bit word each of
  `std::mt19937(seed)` as their seeds (`source_seeds`), as long as no other system
  before them draws from the generator (`cvdrake.diagrams.batch` checks that);
* seeding a source draws its first row at once ("row 0", what its output shows at
  t = 0 before any update); its periodic update at t = k T draws row k + 1.

`gaussian_rows(seed, n, rows)` is a source's rows 0 ... rows - 1 (n entries each) as one
flat array, row 0 first; `noise_stream(seed, sigma, bound, rows)` the same rows through
the `Gain` (sigma) and `Saturation` (+-bound) of `cvdrake.diagrams.sensors.noise_block`.
All are compiled without fastmath (the sums and products in the order libstdc++ does
them) and release the GIL, so threads can draw for different runs at once.
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["source_seeds", "gaussian_rows", "noise_stream", "MT_STATE"]

_N, _M = 624, 397
MT_STATE = _N + 1
"""Entries of an engine's state: the 624 words and the position of the next one."""
_TWO32 = 4294967296.0
_TWO64 = 18446744073709551616.0
_BELOW_ONE = 1.0 - 2.0 ** -53  # std::nextafter(1.0, 0.0)
_JIT = {"cache": True, "nogil": True, "error_model": "numpy"}


@numba.njit(**_JIT)
def _seed(mt, seed):
    """std::mt19937::seed(seed): Knuth's initialisation; the first draw twists."""
    s = np.uint64(seed) & np.uint64(0xFFFFFFFF)
    mt[0] = s
    for i in range(1, _N):
        s = (np.uint64(1812433253) * (s ^ (s >> np.uint64(30))) + np.uint64(i)) \
            & np.uint64(0xFFFFFFFF)
        mt[i] = s
    mt[_N] = _N


@numba.njit(inline="always", **_JIT)
def _twist(mt):
    """libstdc++'s mersenne_twister_engine::_M_gen_rand: the next 624 words."""
    upper, lower, a = np.uint64(0x80000000), np.uint64(0x7FFFFFFF), np.uint64(0x9908B0DF)
    for k in range(_N):
        y = (np.uint64(mt[k]) & upper) | (np.uint64(mt[(k + 1) % _N]) & lower)
        v = np.uint64(mt[(k + _M) % _N]) ^ (y >> np.uint64(1))
        if y & np.uint64(1):
            v ^= a
        mt[k] = v
    mt[_N] = 0


@numba.njit(inline="always", **_JIT)
def _word(mt, i):
    """(the tempered word at position i, the next position), twisting where i = 624."""
    if i >= _N:
        _twist(mt)
        i = 0
    y = np.uint64(mt[i])
    y ^= y >> np.uint64(11)
    y ^= (y << np.uint64(7)) & np.uint64(0x9D2C5680)
    y ^= (y << np.uint64(15)) & np.uint64(0xEFC60000)
    y ^= y >> np.uint64(18)
    return y & np.uint64(0xFFFFFFFF), i + 1


@numba.njit(inline="always", **_JIT)
def _canonical(mt, i):
    """std::generate_canonical<double, 53>: two words, low first, over 2^64, below 1."""
    a, i = _word(mt, i)
    b, i = _word(mt, i)
    r = (float(a) + float(b) * _TWO32) / _TWO64
    if r >= 1.0:
        r = _BELOW_ONE
    return r, i


@numba.njit(**_JIT)
def source_seeds(seed, count):
    """The seeds (uint32, `count`) `SetRandomContext(context, RandomGenerator(seed))` gives
    the first `count` random sources of a diagram: the first words of mt19937(seed)."""
    mt = np.empty(MT_STATE, np.uint32)
    _seed(mt, seed)
    out = np.empty(count, np.uint32)
    i = np.int64(mt[_N])
    for k in range(count):
        out[k], i = _word(mt, i)
    return out


@numba.njit(**_JIT)
def gaussian_rows(seed, n, rows):
    """Rows 0 ... rows - 1 of a Gaussian RandomSource of `n` entries seeded `seed`, flat
    (rows * n,): row 0 is drawn where the source is seeded, row k + 1 by its k-th update."""
    mt = np.empty(MT_STATE, np.uint32)
    _seed(mt, seed)
    out = np.empty(rows * n)
    i = np.int64(mt[_N])
    have, saved = False, 0.0
    for j in range(rows * n):
        if have:
            out[j] = saved
            have = False
            continue
        while True:
            u, i = _canonical(mt, i)
            v, i = _canonical(mt, i)
            x = 2.0 * u - 1.0
            y = 2.0 * v - 1.0
            r2 = x * x + y * y
            if not (r2 > 1.0 or r2 == 0.0):
                break
        mult = math.sqrt(-2.0 * math.log(r2) / r2)
        saved, have = x * mult, True
        out[j] = y * mult
    return out


@numba.njit(**_JIT)
def noise_stream(seed, sigma, bound, rows):
    """`gaussian_rows(seed, len(sigma), rows)` times `sigma` entry by entry, clipped to
    [-bound, bound]: what a `noise_block` (Gain, then Saturation) shows, row by row."""
    n = sigma.size
    out = gaussian_rows(seed, n, rows)
    for j in range(out.size):
        v = sigma[j % n] * out[j]
        lo, hi = -bound[j % n], bound[j % n]
        out[j] = hi if v > hi else (lo if v < lo else v)
    return out
