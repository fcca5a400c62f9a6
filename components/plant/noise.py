"""The plant's sensor-noise generator, specified so that a C plant can match it bit for bit.

numpy's PCG64 + ``standard_normal`` (a ziggurat over 128-bit arithmetic) is
impractical to reproduce outside numpy, and the native plant
(``components/native/plant``) must give the same measurements from the same
seed.  So both use this generator:

- uniform bits: xoshiro256** (Blackman and Vigna, 2018), whose four 64-bit
  state words are filled from the integer ``seed`` (taken modulo 2**64) by
  successive outputs of SplitMix64;
- uniform double in (-1, 1): ``2 * (next() >> 11) * 2**-53 - 1``;
- standard normal: Marsaglia's polar method; of each accepted pair only the
  first value is used (no cached spare), so the whole state is the four words.

Every operation is exact in IEEE double except ``log`` (the same C library
function in CPython's ``math`` and in C) and the correctly rounded ``sqrt``.
"""
from __future__ import annotations

import math

_M64 = (1 << 64) - 1


def splitmix64(x: int) -> tuple[int, int]:
    """One SplitMix64 output and the new counter."""
    x = (x + 0x9E3779B97F4A7C15) & _M64
    z = x
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _M64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _M64
    return z ^ (z >> 31), x


class Xoshiro256:
    """xoshiro256** with a polar-method standard normal; ``state`` is four ints."""

    def __init__(self, seed: int):
        x = int(seed) & _M64
        s = []
        for _ in range(4):
            z, x = splitmix64(x)
            s.append(z)
        self.state = tuple(s)

    def standard_normal(self) -> float:
        # xoshiro256** steps written out on locals: this runs at every plant step, and
        # a method call per 64-bit output cost more than the arithmetic
        s0, s1, s2, s3 = self.state
        u = None
        while True:
            r = (s1 * 5) & _M64
            r = ((((r << 7) | (r >> 57)) & _M64) * 9) & _M64
            t = (s1 << 17) & _M64
            s2 ^= s0
            s3 ^= s1
            s1 ^= s2
            s0 ^= s3
            s2 ^= t
            s3 = ((s3 << 45) | (s3 >> 19)) & _M64
            x = 2.0 * ((r >> 11) * (1.0 / 9007199254740992.0)) - 1.0  # uniform in (-1, 1)
            if u is None:
                u = x
                continue
            s = u * u + x * x
            if 0.0 < s < 1.0:
                self.state = (s0, s1, s2, s3)
                return u * math.sqrt(-2.0 * math.log(s) / s)
            u = None
