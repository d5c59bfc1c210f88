"""Per-environment random streams drawn for a whole batch at once.

Environment ``i`` owns a Philox4x64-10 counter-based stream (Salmon et al., SC'11), bit for bit the
stream of ``numpy.random.Philox`` with the same key: block ``n`` (n = 1, 2, ...) is
``philox4x64_10(counter=(n, 0, 0, 0), key)``, and a uniform is ``(x >> 11) * 2**-53`` as in
``numpy.random.Generator.random``. Keys come from ``SeedSequence`` exactly as ``Philox(seed_seq)``
takes them. A counter-based stream lets the compiled reset draw every resetting environment's block
(numpy's generators would need a Python call per environment, ~2 us each).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["philox_keys", "philox_uniforms", "draw_stream", "box_muller"]

_M0 = np.uint64(0xD2E7470EE14C6C93)
_M1 = np.uint64(0xCA5A826395121157)
_W0 = np.uint64(0x9E3779B97F4A7C15)
_W1 = np.uint64(0xBB67AE8584CAA73B)
_LO32 = np.uint64(0xFFFFFFFF)
_S32 = np.uint64(32)
_S11 = np.uint64(11)
_INV53 = 1.0 / 9007199254740992.0


def philox_keys(seed_seqs: list[np.random.SeedSequence]) -> np.ndarray:
    """Philox keys (n, 2) uint64, one per ``SeedSequence`` (as ``numpy.random.Philox`` takes them)."""
    return np.array([s.generate_state(2, np.uint64) for s in seed_seqs], dtype=np.uint64).reshape(-1, 2)


@njit(cache=True, inline="always")
def _mulhilo(a, b):
    # 64 x 64 -> 128-bit product from 32-bit halves (numba has no uint128)
    a_lo, a_hi = a & _LO32, a >> _S32
    b_lo, b_hi = b & _LO32, b >> _S32
    ll = a_lo * b_lo
    lh = a_lo * b_hi
    hl = a_hi * b_lo
    cross = (ll >> _S32) + (lh & _LO32) + hl
    return a_hi * b_hi + (lh >> _S32) + (cross >> _S32), a * b


@njit(cache=True, inline="always")
def _philox_block(n, k0, k1, out, at):
    """Write the 4 uniforms of block counter ``(n, 0, 0, 0)`` under key ``(k0, k1)`` to
    ``out[at:at + 4]``."""
    c0, c1, c2, c3 = n, np.uint64(0), np.uint64(0), np.uint64(0)
    for _ in range(10):
        hi0, lo0 = _mulhilo(_M0, c0)
        hi1, lo1 = _mulhilo(_M1, c2)
        c0, c1, c2, c3 = hi1 ^ c1 ^ k0, lo1, hi0 ^ c3 ^ k1, lo0
        k0 = k0 + _W0
        k1 = k1 + _W1
    out[at] = (c0 >> _S11) * _INV53
    out[at + 1] = (c1 >> _S11) * _INV53
    out[at + 2] = (c2 >> _S11) * _INV53
    out[at + 3] = (c3 >> _S11) * _INV53


@njit(cache=True)
def draw_stream(i, keys, counters, n_blocks, out):
    """The next ``4 n_blocks`` uniforms of stream ``i`` into ``out`` (1-D); advances ``counters[i]``."""
    for m in range(n_blocks):
        counters[i] += np.uint64(1)
        _philox_block(counters[i], keys[i, 0], keys[i, 1], out, 4 * m)


@njit(cache=True)
def _draw_serial(ids, keys, counters, n_blocks, out):
    for j in range(ids.shape[0]):
        draw_stream(ids[j], keys, counters, n_blocks, out[j])


def philox_uniforms(ids: np.ndarray, keys: np.ndarray, counters: np.ndarray, n_blocks: int) -> np.ndarray:
    """The next ``4 n_blocks`` uniforms in [0, 1) of the streams ``ids`` (distinct indices into
    ``keys`` (B, 2) and ``counters`` (B,), both uint64): rows (len(ids), 4 n_blocks). Advances
    ``counters[ids]`` by ``n_blocks``. (The core draws inside its compiled reset, ``draw_stream``.)"""
    ids = np.ascontiguousarray(ids, dtype=np.int64)
    out = np.empty((ids.shape[0], 4 * int(n_blocks)))
    _draw_serial(ids, keys, counters, int(n_blocks), out)
    return out


@njit(cache=True)
def box_muller(u, out):
    """Standard normals ``out`` (m,) from uniforms ``u`` (>= 2 ceil(m / 2)) in [0, 1): pair ``j``
    gives ``sqrt(-2 ln(1 - u_2j)) (cos 2 pi u_2j+1, sin 2 pi u_2j+1)``."""
    for j in range(0, out.shape[0], 2):
        r = math.sqrt(-2.0 * math.log1p(-u[j]))
        a = 2.0 * math.pi * u[j + 1]
        out[j] = r * math.cos(a)
        if j + 1 < out.shape[0]:
            out[j + 1] = r * math.sin(a)
