"""The finite candidate setups of one index position (``docs/stabbing.md``).

The common arcs of each scan (:func:`scan_windows`), their start angles as the only
table angles worth trying (:func:`candidate_angles`), the coverage matrix
(:func:`arcs_containing`) and its dominance reduction in bounded memory before the
cover ILP (:func:`_reduce_cover`, :func:`_solve_reduced`).
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from gearsight.geometry.points import InspectionPoints
from gearsight.planning.cover import solve_cover
from gearsight.sight.arcs import intersect_groups
from gearsight.sight.windows import (
    TWO_PI,
    IntervalSet,
    Windows,
)

# scan windows and candidates


def scan_windows(
    points: InspectionPoints, iv: IntervalSet, active: NDArray[np.bool_] | None = None
) -> IntervalSet:
    """Common arcs of each scan's points for one index position.

    Parameters
    ----------
    points : InspectionPoints
    iv : IntervalSet
        One row per point (``Windows.for_index``).
    active : ndarray of bool, shape (n_points,), optional
        Points that take part (default all); a scan is served where all its
        active points are.

    Returns
    -------
    IntervalSet
        One row per scan: the table angles that serve every point of the scan.
    """
    act = np.ones(len(points), bool) if active is None else active
    counts = iv.counts
    member = np.repeat(np.arange(len(points)), counts)
    keep = act[member]
    group = points.scan[member[keep]]
    n_members = np.bincount(points.scan[act], minlength=points.scans.shape[0])
    return intersect_groups(iv.start[keep], iv.end[keep], member[keep], group, n_members)


def candidate_angles(sw: IntervalSet) -> NDArray[np.float64]:
    """Finite candidate table angles of one index position (``docs/stabbing.md``).

    The start of every arc, plus 0 when some arc is the full circle.
    """
    c = sw.start
    if np.any(sw.end - sw.start >= TWO_PI - 1e-12):
        c = np.concatenate([c, [0.0]])
    return np.unique(c)


#: Entries of the (candidate x arc) and (row x row) work arrays built at a time
#: by :func:`arcs_containing` and :func:`_dominated`: keeps memory bounded for
#: gears with thousands of scans.
CHUNK_ENTRIES = 1 << 22


def arcs_containing(sw: IntervalSet, omega: NDArray) -> NDArray[np.bool_]:
    """Coverage matrix: ``out[c, s]`` is True when omega[c] lies in a common arc of scan s."""
    scan_of = np.repeat(np.arange(sw.n_rows), sw.counts)
    s, e = sw.start[None, :], sw.end[None, :]
    out = np.zeros((omega.size, sw.n_rows), dtype=bool)
    step = max(1, CHUNK_ENTRIES // max(1, scan_of.size))
    for lo in range(0, omega.size, step):  # blocks of candidates
        w = omega[lo : lo + step, None]
        inside = ((w >= s) & (w <= e)) | ((w + TWO_PI >= s) & (w + TWO_PI <= e))
        r, k = np.nonzero(inside)
        out[lo + r, scan_of[k]] = True
    return out


def _dominated(a: sp.csr_array, cost: NDArray, superset_wins: bool) -> NDArray[np.bool_]:
    """Rows of a 0/1 matrix that another row dominates, decided as ``reduce_cover`` does.

    With ``superset_wins`` (setups), row k dominates row j when row j is a
    subset of row k and ``cost[k] <= cost[j]``; otherwise (items, whose rows are
    covering sets), row k dominates row j when row k is a subset of row j and
    ``cost[k] <= cost[j]``. Of rows that dominate each other (equal rows, equal
    cost) the first is kept.

    The rows that contain row r are the intersection, over the columns of r, of
    the rows holding that column: an AND of bit masks. Memory is one bit per
    (row, column) entry, and the work grows with the number of non-zeros times
    the number of rows over 64, instead of a dense (row x row) overlap matrix.

    Parameters
    ----------
    a : scipy.sparse.csr_array, shape (m, n)
        Rows, non-zero where set (no explicit zeros).
    cost : ndarray, shape (m,)
    superset_wins : bool

    Returns
    -------
    ndarray of bool, shape (m,)
        True for the dominated rows.
    """
    m, n = a.shape
    drop = np.zeros(m, bool)
    if m < 2:
        return drop
    cost = np.asarray(cost, dtype=float)
    size = np.diff(a.indptr)
    n_bytes = 8 * ((m + 63) // 64)
    holders = np.zeros((n, n_bytes), np.uint8)  # holders[c]: bits of the rows holding column c
    a_t = a.T.tocsr()
    step = max(1, CHUNK_ENTRIES // max(1, m))
    for lo in range(0, n, step):
        bits = np.packbits(a_t[lo : lo + step].toarray() != 0, axis=1, bitorder="little")
        holders[lo : lo + bits.shape[0], : bits.shape[1]] = bits
    holders = holders.view(np.uint64)
    everyone = np.ones(m, bool)
    for r in range(m):
        cols = a.indices[a.indptr[r] : a.indptr[r + 1]]
        if cols.size:
            mask = np.bitwise_and.reduce(holders[cols], axis=0)
            sup = np.unpackbits(mask.view(np.uint8), count=m, bitorder="little").view(bool)
        else:
            sup = everyone
        # sup[k]: row r is a subset of row k; equal when the sizes are equal too
        strict = (size != size[r]) | (cost != cost[r])
        if superset_wins:  # r is dropped if a superset row is no dearer
            hit = sup & (cost <= cost[r]) & (strict | (np.arange(m) < r))
            hit[r] = False
            drop[r] = hit.any()
        else:  # every superset row that is no cheaper than r is dropped
            hit = sup & (cost >= cost[r]) & (strict | (np.arange(m) > r))
            hit[r] = False
            drop |= hit
    return drop


def _csr(dense: NDArray[np.bool_]) -> sp.csr_array:
    """A boolean matrix as sparse int8 rows (1 where set), converted a block of rows at a time.

    Only the pattern is used (5 bytes a non-zero with int32 indices).
    """
    step = max(1, CHUNK_ENTRIES // max(1, dense.shape[1]))
    blocks = [
        sp.csr_array(dense[lo : lo + step]).astype(np.int8)
        for lo in range(0, dense.shape[0], step)
    ]
    if not blocks:
        return sp.csr_array(dense.shape, dtype=np.int8)
    return sp.vstack(blocks, format="csr") if len(blocks) > 1 else blocks[0]


def _reduce_cover(
    cover: NDArray[np.bool_], cost: NDArray, group: NDArray
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """:func:`gearsight.planning.cover.reduce_cover`, in bounded memory.

    The same passes in the same order (setups dominated within their group,
    then implied items, then setups left without items, to a fixpoint), with
    the same ties, give the same kept setups and items. ``solve_cover`` on the
    reduced matrix therefore finds nothing more to reduce and hands HiGHS the
    same integer programme, while its dense subset matrices stay small.

    Parameters
    ----------
    cover : ndarray of bool, or scipy.sparse.csr_array (:func:`_csr`), shape (m, n)
    cost : ndarray, shape (m,)
    group : ndarray of int, shape (m,)

    Returns
    -------
    setups, items : ndarray of int
        Indices of the rows and columns kept, ascending.
    """
    a = cover if sp.issparse(cover) else _csr(cover)
    setups = np.flatnonzero(np.diff(a.indptr) > 0)
    items = np.flatnonzero(np.bincount(a.indices, minlength=a.shape[1]) > 0)
    while True:
        changed = False
        sub = a[setups][:, items]
        keep = np.ones(setups.size, bool)
        grp = group[setups]
        for gid in np.unique(grp):
            loc = np.flatnonzero(grp == gid)
            if loc.size >= 2:
                keep[loc[_dominated(sub[loc], cost[setups[loc]], True)]] = False
        if not keep.all():
            setups, sub = setups[keep], sub[keep]
            changed = True
        live = np.ones(items.size)  # the columns of sub still kept
        if items.size > 1:
            implied = _dominated(sub.T.tocsr(), np.zeros(items.size), False)
            if implied.any():
                items = items[~implied]
                live[implied] = 0.0
                changed = True
        nonempty = (sub @ live) > 0  # = a[setups][:, items] has a non-zero in the row, no copy
        if not nonempty.all():
            setups = setups[nonempty]
            changed = True
        if not changed:
            return setups, items


def _solve_reduced(cover, cost, group, group_cost, time_limit):
    """``solve_cover`` on the matrix reduced by :func:`_reduce_cover`.

    Returns the solution and the chosen setups as rows of ``cover``.
    """
    setups, items = _reduce_cover(cover, cost, group)
    if items.size == 0:
        sol = solve_cover(cover, cost, group, group_cost, time_limit=time_limit)
        return sol, sol.setups
    sol = solve_cover(
        cover[np.ix_(setups, items)], cost[setups], group[setups], group_cost, time_limit=time_limit
    )
    return sol, setups[sol.setups]


def _common_arc(sw: IntervalSet, scans, omega: float) -> tuple[float, float]:
    """Intersection of the arcs of ``scans`` that contain omega, as [lo, hi] around omega."""
    lo, hi = -math.inf, math.inf
    for s in scans:
        for a, b in sw.row(s):
            for shift in (0.0, TWO_PI, -TWO_PI):
                if a + shift - 1e-12 <= omega <= b + shift + 1e-12:
                    lo = max(lo, a + shift)
                    hi = min(hi, b + shift)
                    break
            else:
                continue
            break
    if not math.isfinite(lo):  # only full-circle arcs
        return omega - math.pi, omega + math.pi
    return lo, hi


# ---------------------------------------------------------------------------
# unreachable points


def _class_members(w: Windows) -> dict[int, NDArray[np.int64]]:
    """Index positions grouped by index class (rotated copies of each other about z)."""
    return {int(c): np.nonzero(w.index_class == c)[0] for c in np.unique(w.index_class)}
