"""Benchmark: the vectorised 2-opt against the scalar reference it reproduces.

Workload: one setup's scan order, ``n`` scans with random ends in a 60 mm
cube and the default machine's CMM move times between them (the instances of
``tests/test_two_opt.py``), started from the identity order. Both functions
make the same moves (tested); the reference is the baseline, timed in the same
run, for the sizes where it ends in reasonable time, and the vectorised 2-opt
alone for a setup of the 200-tooth job's size (about 290 scans). CPU time
(``time.process_time``), best of ``--repeat``.

    python benchmarks/bench_two_opt.py [--repeat 3] [--sizes 40 80 120] [--large 290]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from gearsight.planning.sequence import _two_opt_reference
from gearsight.planning.timing import MachineTimes, cmm_move_time
from gearsight.planning.two_opt import two_opt
from machine import describe


def cmm_times(n: int, seed: int) -> np.ndarray:
    """CMM move times (s) between the 2n ends of n random scans."""
    ends = np.random.default_rng(seed).uniform(0, 60, (2 * n, 3))
    d = np.linalg.norm(ends[:, None] - ends[None], axis=2)
    return np.asarray(cmm_move_time(d, MachineTimes()), float)


def best(f, repeat: int) -> tuple[float, object]:
    """Least CPU time of ``repeat`` calls of ``f``, and its result."""
    out, t_min = None, float("inf")
    for _ in range(repeat):
        t0 = time.process_time()
        out = f()
        t_min = min(t_min, time.process_time() - t0)
    return t_min, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--sizes", type=int, nargs="+", default=[40, 80, 120])
    ap.add_argument("--large", type=int, default=290)
    a = ap.parse_args()
    print(f"Machine: {describe()}")
    print(f"{'scans':>6} {'reference (s)':>14} {'vectorised (s)':>15} {'ratio':>8}  same tour")
    for n in a.sizes:
        t = cmm_times(n, n)
        start = (list(range(n)), [False] * n)
        t_ref, ref = best(lambda: _two_opt_reference(*start, t), a.repeat)  # noqa: B023
        t_vec, vec = best(lambda: two_opt(*start, t), a.repeat)  # noqa: B023
        same = list(ref[0]) == list(vec[0]) and list(ref[1]) == list(vec[1])
        print(f"{n:>6} {t_ref:>14.3f} {t_vec:>15.3f} {t_ref / t_vec:>7.1f}x  {same}")
    n = a.large
    t = cmm_times(n, n)
    t_vec, _ = best(lambda: two_opt(list(range(n)), [False] * n, t), a.repeat)
    print(f"{n:>6} {'(not run)':>14} {t_vec:>15.3f}")


if __name__ == "__main__":
    main()
