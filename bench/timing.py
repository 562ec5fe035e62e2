"""Timing helper shared by the bench scripts (run from the repository as `python bench/...`,
which puts this folder on the import path)."""

import time


def per_call(fn, n=2000):
    """Mean wall time [s] of one call of `fn()` over `n` calls, after one uncounted call."""
    fn()
    start = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - start) / n
