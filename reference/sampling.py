"""Sample counts as Mitsuba's multijitter sampler takes them: it rounds a request of
n up to a ⌊√n⌋ × ⌈n/⌊√n⌋⌉ grid (`sampler_count`); `valid_floor` is the largest
count at or below n that it takes as it is. The render, the chunk plan, the cache
key and the Mitsuba export all count samples this way.
"""

from __future__ import annotations

import math


def next_power_of_two(n: int) -> int:
    """The smallest power of two greater than n."""
    return 1 << max(int(n), 0).bit_length()


def sampler_count(n: int) -> int:
    """The sample count multijitter really takes for a request of n (it rounds n up
    to a ⌊√n⌋ × ⌈n/⌊√n⌋⌉ grid)."""
    n = max(int(n), 1)
    a = max(int(math.isqrt(n)), 1)
    return a * -(-n // a)


def valid_floor(n: int) -> int:
    """The largest count ≤ n that multijitter takes as it is (1 always is)."""
    n = max(int(n), 1)
    while sampler_count(n) != n:
        n -= 1
    return n


__all__ = ["next_power_of_two", "sampler_count", "valid_floor"]
