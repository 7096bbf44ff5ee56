"""Portable pseudo-random streams, bit-identical in Python and C.

numpy's PCG64 exists only in numpy; the native (C) FMUs must draw exactly the
same noise as the Python cores, so every core draws from this generator, and
``native/common/prng.c`` is the same algorithm written in C. Only integer
arithmetic modulo 2**64 and ``sqrt``, ``log``, ``cos`` (glibc in both languages)
are used, in a fixed order.

* seeding: SplitMix64 (Steele, Lea, Flood 2014) over the key words
  ``(seed, purpose, index)``, so every (seed, purpose) pair is its own stream
  and a counter-based draw ``(seed, purpose, k)`` needs no stored state;
* generator: xoshiro256** 1.0 (Blackman, Vigna 2018);
* uniform: the top 53 bits, ``(x >> 11) * 2**-53`` in [0, 1);
* normal: Box-Muller, cosine branch only (one normal per two uniforms),
  ``sqrt(-2 log(1 - u1)) * cos(2 pi u2)``.
"""
from __future__ import annotations

import math

__all__ = ["Stream", "splitmix64", "derive_key"]

MASK64 = 0xFFFFFFFFFFFFFFFF
GOLDEN = 0x9E3779B97F4A7C15
TWO_PI = 6.283185307179586
TWO_M53 = 1.0 / 9007199254740992.0


def _mix(z: int) -> int:
    """SplitMix64's output function (finalizer) of ``z``."""
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK64
    return z ^ (z >> 31)


def splitmix64(state: int) -> tuple[int, int]:
    """One SplitMix64 step: returns ``(new_state, output)``."""
    state = (state + GOLDEN) & MASK64
    return state, _mix(state)


def derive_key(*words: int) -> int:
    """Hash key words (any Python ints, taken modulo 2**64) into one 64-bit key.

    ``h = 0; for w in words: h = mix(h ^ w + GOLDEN)``.
    """
    h = 0
    for w in words:
        h = _mix(((h ^ (int(w) & MASK64)) + GOLDEN) & MASK64)
    return h


class Stream:
    """A xoshiro256** stream keyed by ``(seed, purpose, index)``.

    Parameters
    ----------
    seed : int
        The user's seed (negative seeds are taken modulo 2**64, as C does).
    purpose : int
        Which stream of the model (sensor noise, turbulence...): streams of one
        seed with different purposes are independent.
    index : int
        A counter for counter-based draws (one stream per sample), default 0.
    """

    __slots__ = ("s",)

    def __init__(self, seed: int = 0, purpose: int = 0, index: int = 0) -> None:
        sm = derive_key(seed, purpose, index)
        s = []
        for _ in range(4):
            sm, out = splitmix64(sm)
            s.append(out)
        if not any(s):  # xoshiro's one forbidden state; unreachable in practice
            s[0] = 1
        self.s = s

    def next_u64(self) -> int:
        """The next 64-bit output of xoshiro256**."""
        s0, s1, s2, s3 = self.s
        x = (s1 * 5) & MASK64
        result = ((((x << 7) | (x >> 57)) & MASK64) * 9) & MASK64
        t = (s1 << 17) & MASK64
        s2 ^= s0
        s3 ^= s1
        s1 ^= s2
        s0 ^= s3
        s2 ^= t
        s3 = ((s3 << 45) | (s3 >> 19)) & MASK64
        self.s = [s0, s1, s2, s3]
        return result

    def uniform(self) -> float:
        """A double uniform in [0, 1) (53 random bits)."""
        return (self.next_u64() >> 11) * TWO_M53

    def normal(self) -> float:
        """A standard normal deviate (Box-Muller, cosine branch)."""
        return self.normals(1)[0]

    def normals(self, n: int) -> list[float]:
        """``n`` standard normals, drawn in order.

        Each is ``sqrt(-2 log(1 - u1)) * cos(2 pi u2)`` with u1, u2 two successive
        uniforms; the xoshiro256** steps are written out here (same arithmetic as
        `next_u64`) because this is the hot path of every noisy core.
        """
        s0, s1, s2, s3 = self.s
        out = []
        sqrt, log, cos = math.sqrt, math.log, math.cos
        for _ in range(n):
            x = (s1 * 5) & MASK64
            r1 = ((((x << 7) | (x >> 57)) & MASK64) * 9) & MASK64
            t = (s1 << 17) & MASK64
            s2 ^= s0
            s3 ^= s1
            s1 ^= s2
            s0 ^= s3
            s2 ^= t
            s3 = ((s3 << 45) | (s3 >> 19)) & MASK64
            x = (s1 * 5) & MASK64
            r2 = ((((x << 7) | (x >> 57)) & MASK64) * 9) & MASK64
            t = (s1 << 17) & MASK64
            s2 ^= s0
            s3 ^= s1
            s1 ^= s2
            s0 ^= s3
            s2 ^= t
            s3 = ((s3 << 45) | (s3 >> 19)) & MASK64
            u1 = 1.0 - (r1 >> 11) * TWO_M53  # (0, 1]: log is finite
            u2 = (r2 >> 11) * TWO_M53
            out.append(sqrt(-2.0 * log(u1)) * cos(TWO_PI * u2))
        self.s = [s0, s1, s2, s3]
        return out

    def get_state(self) -> list[int]:
        """The four state words (JSON-able)."""
        return list(self.s)

    def set_state(self, state: list[int]) -> None:
        """Restore a state returned by `get_state`."""
        words = [int(w) for w in state]
        if len(words) != 4 or any(w < 0 or w > MASK64 for w in words) or not any(words):
            raise ValueError(f"prng state must be 4 words in [0, 2**64), not all zero; got {state!r}")
        self.s = words
