"""The machine's parallel throughput: how much more work two processes get done at once than one.

Its own module: the pool's spawned processes import the function they run by its module, and
they never import a package's ``__main__``.
"""

from __future__ import annotations

import time


def burn(count: int) -> None:
    total = 0
    for value in range(count):
        total += value * value


def parallel_throughput(processes: int = 2, count: int = 15_000_000) -> float:
    """How much more work ``processes`` processes get done at once than one: a pure-Python busy
    loop (no memory traffic, no threads) alone, then in each of ``processes`` processes side by
    side. Near ``processes`` on a machine with that many cores to give; near 1 where the "cores"
    share one (what a virtual machine's may do)."""
    import multiprocessing

    started = time.perf_counter()
    burn(count)
    alone = time.perf_counter() - started
    with multiprocessing.get_context("spawn").Pool(processes) as pool:
        pool.map(burn, [count // 10] * processes)  # the processes' start is not timed
        started = time.perf_counter()
        pool.map(burn, [count] * processes)
        together = time.perf_counter() - started
    return processes * alone / together
