"""What two processes can do on this machine: the ceiling for a sweep's speedup.

Pure-Python CPU work, one job alone vs two at once in a process pool; the ratio of
throughputs is the best speedup any process-parallel sweep can show here.
"""

from __future__ import annotations

import multiprocessing as mp
import time


def _work(n: int) -> int:
    s = 0
    for i in range(n):
        s += i * i
    return s


def bench_cores(n: int = 20_000_000) -> float:
    with mp.Pool(2) as pool:
        pool.map(_work, [10, 10])
        t0 = time.perf_counter()
        pool.map(_work, [n])
        one = time.perf_counter() - t0
        t0 = time.perf_counter()
        pool.map(_work, [n, n])
        two = time.perf_counter() - t0
    ratio = 2.0 * one / two
    print(f"== cores: pure CPU work, 2 processes vs 1: {ratio:.2f}x throughput "
          "(the ceiling for any sweep speedup here) ==")
    return ratio


if __name__ == "__main__":
    from timing import no_options  # tools/ is on the path of a script run from it

    no_options(__doc__)
    bench_cores()
