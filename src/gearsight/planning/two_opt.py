"""2-opt on an oriented scan path, vectorised, with an O(1) move delta.

The path visits scans ``order[0], order[1], ...``; scan ``k`` visited with
``flip = False`` is entered at end ``2k`` and left at end ``2k + 1`` (flipped:
entered at ``2k + 1``, left at ``2k``). The cost of the path is the sum of
``t[exit of position p, entry of position p + 1]`` over its consecutive
positions (``t``, shape ``(2n, 2n)``, seconds: the CMM move times between scan
ends, :func:`gearsight.planning.sequence._end_times`).

A 2-opt move reverses the stretch of positions ``i..j`` (``i <= j``) and flips
each of its scans. With ``E[p]`` and ``X[p]`` the entry and exit ends of the
scan at position ``p``, the flipped scan at a new position is entered at its
old ``X`` and left at its old ``E``, so the move changes the cost by

    delta(i, j) = [i > 0]     (t[X[i-1], X[j]]   - t[X[i-1], E[i]])
                + [j < n - 1] (t[E[i],   E[j+1]] - t[X[j],   E[j+1]])
                + sum_{p=i}^{j-1} (t[E[p+1], X[p]] - t[X[p], E[p+1]]),

the two boundary arcs plus the internal arcs walked backwards. The last sum
is a difference of prefix sums ``P[j] - P[i]`` of ``R - F`` (``F[p] =
t[X[p], E[p+1]]`` forward, ``R[p] = t[E[p+1], X[p]]`` backwards), so every
delta is O(1) and all ``j`` of one ``i`` are one numpy expression. The CMM
move times are symmetric (``t = t.T``: Euclidean distances, and the checked
3D moves are stored both ways), so ``R = F`` and the sum is 0; the prefix
sums keep the function right for any ``t``.

:func:`two_opt` makes exactly the moves of the scalar reference
(:func:`gearsight.planning.sequence._two_opt_reference`): it scans ``i``
upwards and, for each ``i``, ``j`` from ``i`` upwards, takes the first move
that lowers the cost by more than ``tol``, goes on with the next ``j`` on the
changed path, and repeats whole passes until one makes no move. The reference
decides ``c2 < cost - tol`` on path costs summed left to right in floating
point; the delta here is computed differently, so the two can disagree only
when the delta lies within rounding error of ``-tol``. The rounding error of
both is at most ``GUARD_ULPS * (n + 8) * eps * scale`` (``scale``: the sum of
the absolute arc times involved, a bound of the standard ``gamma_n`` error of
a sum of ``n`` terms), and a delta within that band of ``-tol`` is decided by
summing the two paths exactly as the reference does. Every decision is
therefore the reference's (``tests/test_two_opt.py`` checks identical tours on
seeded random instances, symmetric and not).

A pass costs ``O(n)`` numpy expressions of length ``<= n`` plus ``O(n)`` per
move, against ``O(n^3)`` Python operations per pass for the reference.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

#: Safety factor on the floating-point error bound of a delta (see the module docstring).
GUARD_ULPS = 8.0


def _seq_sum(values) -> float:
    """Left-to-right floating-point sum, as the reference's path cost adds its arcs."""
    c = 0.0
    for v in values:
        c += v
    return float(c)


def path_arcs(order: NDArray, flip: NDArray, t: NDArray) -> NDArray:
    """The transition times of an oriented path in visiting order, shape (n - 1,), s.

    Parameters
    ----------
    order : (n,) int
        Scans in visiting order.
    flip : (n,) bool
        Whether each is scanned backwards.
    t : (2n, 2n) float
        Move times between scan ends (s).
    """
    order = np.asarray(order, np.int64)
    flip = np.asarray(flip, bool)
    e = 2 * order + flip
    x = 2 * order + 1 - flip
    return t[x[:-1], e[1:]]


def path_cost(order, flip, t) -> float:
    """Transition time of an oriented path (s), summed left to right like the reference."""
    if len(order) < 2:
        return 0.0
    return _seq_sum(path_arcs(order, flip, t).tolist())


def two_opt(order, flip, t: NDArray, tol: float = 1e-9) -> tuple[list[int], list[bool], float]:
    """2-opt with direction flips on an oriented path: the reference's moves, vectorised.

    Parameters
    ----------
    order : sequence of int, length n
        Starting visiting order of the scans ``0..n-1``.
    flip : sequence of bool, length n
        Starting directions.
    t : (2n, 2n) float
        Move times between scan ends (s); need not be symmetric.
    tol : float
        A move is made when it lowers the cost by more than this (s).

    Returns
    -------
    order : list of int
    flip : list of bool
    cost : float
        The path's transition time (s), summed as the reference sums it.
    """
    order = np.array(order, np.int64)
    flip = np.array(flip, bool)
    n = order.size
    if n < 2:
        # a single scan: reversing it changes no arc
        return order.tolist(), flip.tolist(), 0.0
    t = np.asarray(t, float)
    eps = np.finfo(float).eps
    rel = GUARD_ULPS * (n + 8) * eps

    def state():
        e = 2 * order + flip
        x = 2 * order + 1 - flip
        f = t[x[:-1], e[1:]]
        r = t[e[1:], x[:-1]]
        p = np.concatenate([[0.0], np.cumsum(r - f)])
        return e, x, f, r, p, float(np.sum(np.abs(f)) + np.sum(np.abs(r)))

    def exact_better(i: int, j: int, e, x, f, r) -> bool:
        """The reference's own test of move (i, j): c2 < cost - tol, both summed left to right."""
        cur = _seq_sum(f.tolist())
        new = f[: max(i - 1, 0)].tolist()
        if i > 0:
            new.append(t[x[i - 1], x[j]])
        new += r[i:j][::-1].tolist()
        if j < n - 1:
            new.append(t[e[i], e[j + 1]])
            new += f[j + 1 :].tolist()
        return _seq_sum(new) < cur - tol

    e, x, f, r, p, scale = state()
    improved = True
    while improved:
        improved = False
        for i in range(n):
            j0 = i
            while j0 < n:
                js = np.arange(j0, n)
                d = p[js] - p[i]
                mag = np.abs(p[js]) + abs(p[i])
                if i > 0:
                    a = t[x[i - 1], x[js]]
                    b = t[x[i - 1], e[i]]
                    d = d + (a - b)
                    mag = mag + np.abs(a) + abs(b)
                inner = js < n - 1
                jn = js[inner]
                c = t[e[i], e[jn + 1]]
                d[inner] += c - f[jn]
                mag[inner] += np.abs(c) + np.abs(f[jn])
                guard = rel * (4.0 * scale + mag)
                cand = np.nonzero(d < -tol + guard)[0]
                hit = -1
                for k in cand.tolist():
                    if d[k] < -tol - guard[k] or exact_better(i, j0 + k, e, x, f, r):
                        hit = j0 + k
                        break
                if hit < 0:
                    break
                order[i : hit + 1] = order[i : hit + 1][::-1].copy()
                flip[i : hit + 1] = ~flip[i : hit + 1][::-1]
                e, x, f, r, p, scale = state()
                improved = True
                j0 = hit + 1
    return order.tolist(), flip.tolist(), path_cost(order, flip, t)
