"""Sequencing of a plan's setups and scans for the least travel, with proven lower bounds.

Given the setups of a plan (the cover chose them), the time of the plan
(:func:`gearsight.planning.schedule.time_plan`) still depends on two orders:

* the **scans within a fixed setup**, and the direction in which each profile is
  scanned: the CMM moves from the last point of one scan to the first of the
  next (``cmm_move_time`` of the distance). A profile's own scanning time does
  not depend on its direction (the probe path is the profile moved rigidly);
* the **setups**: grouped by head index (one head change per group), and the
  table angles within each group and across groups, which cost rotary index
  time.

Both are travelling-salesman paths. :func:`sequence_setups` orders them: exact
dynamic programming for setups of at most :data:`EXACT_SCANS` scans, else
nearest neighbour and 2-opt with direction flips; the setups by
:func:`~gearsight.planning.setup_order.order_setups` (head changes, rotary
index time and the CMM moves between setups; a new order is kept only when
it is faster than the given one, which need not be grouped). With the 3D
scene of exact windows (:mod:`gearsight.planning.moves`) the scan-to-scan
moves are checked for clearance as ``gearsight verify`` checks them; a move
that is not clear costs its retracted route, and a setup whose best order
still needs one is split there (:func:`split_setup`).

:func:`sequencing_bound` proves a lower bound on the total time over **all
orders of the same setups**: the head changes (one per group), the fixed
parts, and assignment relaxations of both paths (each scan, and each setup,
is entered once; the cheapest entry of each, matched one to one, bounds any
path from below). It is exact (gap 0) when the dynamic programme ran and the
table order is forced.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment

from gearsight.geometry.points import InspectionPoints
from gearsight.planning.moves import FORBIDDEN, RETRACTED, SetupMoves
from gearsight.planning.plan_model import Setup
from gearsight.planning.schedule import _gotos, _probe_positions, setup_transit_time, time_plan
from gearsight.planning.setup_order import _rotary_cost, order_setups, rotary_bound, transit_bound
from gearsight.planning.timing import MachineTimes, cmm_move_time, rotary_index_time
from gearsight.planning.two_opt import two_opt
from gearsight.sight.head import IndexPositions
from gearsight.sight.probe import Probe

#: Setups with at most this many scans are ordered exactly (Held-Karp).
EXACT_SCANS = 8


# ---------------------------------------------------------------------------
# scans within a setup


def _scan_blocks(points: InspectionPoints, s: Setup) -> list[NDArray[np.int64]]:
    """The points of each scan of a fixed setup, in the setup's order."""
    out, pos = [], 0
    for sc in s.scans:
        n = int(np.sum(points.scan[s.points] == sc))
        out.append(s.points[pos : pos + n])
        pos += n
    return out


def _end_times(ends: NDArray, times: MachineTimes) -> NDArray:
    """CMM move times between all scan ends, shape (2n, 2n); ends[2k], ends[2k+1] of scan k."""
    d = np.linalg.norm(ends[:, None, :] - ends[None, :, :], axis=2)
    return np.asarray(cmm_move_time(d, times), dtype=float)


def _path_cost(order, flip, t) -> float:
    """Transition time of scans visited in ``order`` with directions ``flip``."""
    c = 0.0
    for (i, fi), (j, fj) in zip(
        zip(order[:-1], flip[:-1], strict=True), zip(order[1:], flip[1:], strict=True), strict=True
    ):
        c += t[2 * i + (0 if fi else 1), 2 * j + (1 if fj else 0)]
    return c


def _held_karp(t: NDArray, n: int) -> tuple[list[int], list[bool], float]:
    """Exact shortest path over n oriented scans (any start), O(2^n n^2)."""
    inf = math.inf
    # state (mask, last, flipped) -> cost; entry of scan j unflipped at end 2j, exit at 2j+1
    best = {}
    for j in range(n):
        for f in (False, True):
            best[(1 << j, j, f)] = (0.0, None)
    for mask in range(1, 1 << n):
        for j in range(n):
            if not mask >> j & 1:
                continue
            for f in (False, True):
                key = (mask, j, f)
                if key not in best:
                    continue
                c0 = best[key][0]
                out_end = 2 * j + (0 if f else 1)
                for k in range(n):
                    if mask >> k & 1:
                        continue
                    for g in (False, True):
                        c = c0 + t[out_end, 2 * k + (1 if g else 0)]
                        nk = (mask | 1 << k, k, g)
                        if c < best.get(nk, (inf, None))[0] - 1e-12:
                            best[nk] = (c, key)
    full = (1 << n) - 1
    end = min(
        ((full, j, f) for j in range(n) for f in (False, True)),
        key=lambda k: (best[k][0], k[1], k[2]),
    )
    cost = best[end][0]
    order, flip = [], []
    k = end
    while k is not None:
        order.append(k[1])
        flip.append(k[2])
        k = best[k][1]
    return order[::-1], flip[::-1], cost


def _two_opt_reference(order, flip, t) -> tuple[list[int], list[bool], float]:
    """2-opt on an oriented path: reversing a stretch reverses and flips its scans.

    The scalar reference, ``O(n^3)`` per pass; the planner uses
    :func:`gearsight.planning.two_opt.two_opt`, which makes the same moves.
    """
    order, flip = list(order), list(flip)
    cost = _path_cost(order, flip, t)
    improved = True
    while improved:
        improved = False
        for i in range(len(order)):
            for j in range(i, len(order)):
                o2 = order[:i] + order[i : j + 1][::-1] + order[j + 1 :]
                f2 = flip[:i] + [not f for f in flip[i : j + 1][::-1]] + flip[j + 1 :]
                c2 = _path_cost(o2, f2, t)
                if c2 < cost - 1e-9:
                    order, flip, cost, improved = o2, f2, c2, True
    return order, flip, cost


def _assignment_bound(c: NDArray) -> float:
    """Lower bound of a Hamiltonian path with a free start: assignment with a dummy node.

    ``c[i, j]`` is the least cost of going from node i to node j.
    """
    n = c.shape[0]
    if n <= 1:
        return 0.0
    m = np.zeros((n + 1, n + 1))
    m[:n, :n] = c
    np.fill_diagonal(m, 1e18)
    r, k = linear_sum_assignment(m)
    return float(m[r, k].sum())


def _arcs(order, flip) -> list[tuple[int, int]]:
    """The (exit end, entry end) pairs of scans visited in ``order`` with directions ``flip``."""
    return [
        (2 * i + (0 if fi else 1), 2 * j + (1 if fj else 0))
        for (i, fi), (j, fj) in zip(
            zip(order[:-1], flip[:-1], strict=True),
            zip(order[1:], flip[1:], strict=True),
            strict=True,
        )
    ]


def order_scans(
    points: InspectionPoints,
    s: Setup,
    a: NDArray,
    probe: Probe,
    times: MachineTimes,
    moves: SetupMoves | None = None,
    reorder: bool = True,
    clearance_mm: float = 0.0,
) -> tuple[Setup, float, float, float, list[int]]:
    """The scans of a fixed setup in the order and directions of the least CMM travel.

    With ``moves`` (the 3D scene, :class:`~gearsight.planning.moves.SetupMoves`)
    every scan-to-scan move of the orders compared is checked as
    ``gearsight verify`` checks it, lazily: the orders are solved with direct
    move times, the moves of the best order not yet checked are checked, a
    move that does not keep the clearance gets the time of its retracted route
    (or :data:`~gearsight.planning.moves.FORBIDDEN_S`), and the orders are
    solved again until the best order holds only checked moves. As unchecked
    moves are never dearer than checked ones, the order found is the best
    over all orders with checked times, and the bounds stay bounds. With
    ``reorder=False`` the given order is kept (its moves checked). Without
    ``moves`` the DMIS program goes through its two ``GOTO`` points at every
    profile change (``docs/dmis.md``), so every move costs
    ``2 cmm_move_time(clearance_mm)`` more; with ``moves`` the returned setup
    has ``direct_moves`` set (the program moves straight where the planner
    checked it clear, and the setup is split where it did not).

    Returns
    -------
    setup : Setup
        Reordered (or ``s`` itself when no order is faster).
    transitions : float
        Its scan-to-scan travel time (s), retracted routes included.
    given : float
        That time in the given order (s).
    lower_bound : float
        A proven lower bound of that time over all orders and directions (s).
    breaks : list of int
        Positions k (1 <= k < number of scans) of the returned setup's scans
        where the move into scan k goes through the retracted route: the setup
        is to be split there (:func:`split_setup`).
    """
    if moves is not None and not s.direct_moves:
        s = dataclasses.replace(s, direct_moves=True)
    blocks = _scan_blocks(points, s)
    n = len(blocks)
    if n <= 1:
        return s, 0.0, 0.0, 0.0, []
    firsts = np.array([b[0] for b in blocks])
    lasts = np.array([b[-1] for b in blocks])
    ends = np.empty((2 * n, 3))
    ends[0::2] = _probe_positions(points, firsts, s.table_angle, a, probe.standoff)
    ends[1::2] = _probe_positions(points, lasts, s.table_angle, a, probe.standoff)
    t = _end_times(ends, times)
    if not s.direct_moves:  # out to the GOTO, GOTO to GOTO, in from the GOTO
        t = t + 2.0 * float(cmm_move_time(clearance_mm, times))
    end_point = np.empty(2 * n, np.int64)
    end_point[0::2], end_point[1::2] = firsts, lasts
    route = np.zeros((2 * n, 2 * n), np.int64)
    checked = np.zeros((2 * n, 2 * n), bool)

    def check(arcs: list[tuple[int, int]]) -> bool:
        """Check the moves not yet checked; whether there were any."""
        new = [(u, v) for u, v in arcs if not checked[u, v]]
        if moves is None or not new:
            return False
        u, v = np.array(new).T
        c, r = moves.costs(s, end_point[u], end_point[v])
        t[u, v] = t[v, u] = c
        route[u, v] = route[v, u] = r
        checked[u, v] = checked[v, u] = True
        return True

    base = list(range(n)), [False] * n
    while True:
        check(_arcs(*base))
        base_cost = _path_cost(*base, t)
        if n <= EXACT_SCANS:
            order, flip, cost = _held_karp(t, n)
            bound = cost
        else:
            order, flip, cost = two_opt(*base, t)
            pair = t.reshape(n, 2, n, 2).min(axis=(1, 3))
            bound = min(_assignment_bound(pair), cost)
        if not check(_arcs(order, flip)):
            break
    if not reorder or cost >= base_cost - 1e-9:
        order, flip, cost = base[0], base[1], base_cost
    breaks = [k + 1 for k, (u, v) in enumerate(_arcs(order, flip)) if route[u, v] == RETRACTED]
    if order == base[0] and flip == base[1]:
        return s, base_cost, base_cost, min(bound, base_cost), breaks
    pts = np.concatenate(
        [blocks[i][::-1] if f else blocks[i] for i, f in zip(order, flip, strict=True)]
    )
    new = Setup(
        index=s.index,
        table_angle=s.table_angle,
        kind=s.kind,
        scans=[s.scans[i] for i in order],
        points=pts,
        point_omega=np.full(pts.size, s.table_angle),
        arc=s.arc,
        direct_moves=s.direct_moves,
    )
    return new, cost, base_cost, bound, breaks


def split_setup(points: InspectionPoints, s: Setup, breaks: list[int]) -> list[Setup]:
    """A fixed setup cut before each scan position in ``breaks``, at one head index and angle.

    The parts are measured one after the other; between two parts the probe
    takes the retracted route (retract, straight move, approach), which
    ``gearsight verify`` checks as a change of setup and
    :func:`~gearsight.planning.schedule.time_plan` times as such.
    """
    if not breaks:
        return [s]
    blocks = _scan_blocks(points, s)
    cuts = [0, *breaks, len(blocks)]
    if any(hi <= lo for lo, hi in zip(cuts[:-1], cuts[1:], strict=True)):
        raise ValueError(f"breaks {breaks} must rise strictly within 1..{len(blocks) - 1}")
    out = []
    for lo, hi in zip(cuts[:-1], cuts[1:], strict=True):
        pts = np.concatenate(blocks[lo:hi])
        out.append(
            Setup(
                index=s.index,
                table_angle=s.table_angle,
                kind=s.kind,
                scans=list(s.scans[lo:hi]),
                points=pts,
                point_omega=np.full(pts.size, s.table_angle),
                arc=s.arc,
                direct_moves=s.direct_moves,
            )
        )
    return out


def sequence_setups(
    setups: list[Setup],
    points: InspectionPoints,
    index: IndexPositions,
    probe: Probe,
    times: MachineTimes,
    reorder: bool = True,
    moves: SetupMoves | None = None,
    clearance_mm: float = 0.0,
) -> tuple[list[Setup], dict[str, float]]:
    """Order the scans of every fixed setup and the setups themselves.

    With ``reorder=False`` the setups are kept as given and only their travel
    and its bounds are returned. With ``moves`` every CMM move within a fixed
    setup is checked in the 3D scene (:func:`order_scans`); a setup whose best
    order needs a retracted route is split there (:func:`split_setup`), after
    the setups are ordered, so that its parts stay together.

    Returns
    -------
    setups : list of Setup
    bounds : dict
        ``scan_travel_s`` and ``scan_travel_lower_bound_s`` (scan-to-scan CMM
        travel within setups, retracted routes included), ``rotary_s`` and
        ``rotary_lower_bound_s`` (rotary index moves between setups),
        ``head_index_lower_bound_s`` (one change per head position), seconds.
        With ``moves`` also the counts ``in_setup_moves_checked`` (moves
        checked in the scene), ``in_setup_moves_retracted`` (scan-to-scan
        moves routed through a retract: the setups split) and
        ``in_setup_moves_unclear`` (moves that neither route keeps clear: the
        plan fails verify there; moves along a profile count here too, as no
        order avoids them). ``setup_changes_checked`` counts the changes
        between setups checked in the scene
        (:class:`~gearsight.planning.setup_changes.SetupChanges`) and
        ``setup_changes_unclear`` those of the returned order that no route
        clears (no order of the setups avoided them; the plan fails verify
        there); ``setup_changes_lifted`` counts the changes routed via a safe
        height (the setup entered records ``lift_mm``).
    """
    out, trav, trav_lb = [], 0.0, 0.0
    breaks: dict[int, list[int]] = {}
    n_retracted = n_unclear = 0
    for s in setups:
        if s.kind == "fixed":
            new, c, base, lb, cut = order_scans(
                points, s, index.a[s.index], probe, times, moves, reorder, clearance_mm
            )
            s = new
            trav += c
            trav_lb += lb
            breaks[id(s)] = cut
            n_retracted += len(cut)
            if moves is not None:
                n_unclear += _unclear_moves(points, s, moves)
        out.append(s)
    changes = moves.changes if moves is not None else None

    def transit(seq: list[Setup]) -> dict:  # each setup's first and last GOTO (Transit)
        return {id(s): _gotos(points, s, index, probe, clearance_mm) for s in seq if s.points.size}

    if reorder:
        out = order_setups(out, times, changes, transit(out))
    out = [part for s in out for part in split_setup(points, s, breaks.get(id(s), []))]
    n_lifted = 0
    if changes is not None:  # the route of each change: plain, or via a safe height
        for k in range(1, len(out)):
            lift = changes.route(out[k - 1], out[k])
            if lift:
                out[k] = dataclasses.replace(out[k], lift_mm=float(lift))
                n_lifted += 1
    bounds: dict[str, float] = {
        "head_index_lower_bound_s": len({s.index for s in out}) * times.head_index_s,
        "scan_travel_s": trav,
        "scan_travel_lower_bound_s": trav_lb,
        "rotary_s": _rotary_cost(out, times),
        "rotary_lower_bound_s": rotary_bound(out, times),
        "setup_transit_lower_bound_s": transit_bound(out, times, transit(out)),
    }
    if moves is not None:
        bounds["in_setup_moves_checked"] = moves.checked
        bounds["in_setup_moves_retracted"] = n_retracted
        bounds["in_setup_moves_unclear"] = n_unclear
    if changes is not None:
        bounds["setup_changes_checked"] = changes.checked
        bounds["setup_changes_lifted"] = n_lifted
        bounds["setup_changes_unclear"] = len(changes.unclear(out))
    return out, bounds


def _unclear_moves(points: InspectionPoints, s: Setup, moves: SetupMoves) -> int:
    """Moves of a fixed setup, in its order, that neither route keeps clear (count).

    Scan-to-scan moves come from the cache of :func:`order_scans`; the moves
    along each profile, between its consecutive points, are checked here.
    """
    if s.points.size < 2:
        return 0
    _, route = moves.costs(s, s.points[:-1], s.points[1:])
    return int(np.count_nonzero(route == FORBIDDEN))


def sequencing_bound(totals: dict[str, float], bounds: dict[str, float]) -> dict[str, float]:
    """Proven lower bound on the plan's total time over all orders of its setups, and the gap.

    The total less its travel (scan-to-scan, rotary index and head changes),
    plus the lower bounds of that travel: at least one head change per head
    position used, the assignment bounds, among them that of the CMM moves
    from one setup's last ``GOTO`` to the next one's first (``setup_transit_s``
    and ``setup_transit_lower_bound_s``, :func:`~gearsight.planning.setup_order.transit_bound`;
    0 when not given); every other part of the time
    does not depend on the order (retracts: one per setup; sampling and
    profile scanning: fixed per scan).
    """
    travel = (
        bounds["scan_travel_s"]
        + bounds["rotary_s"]
        + totals["head_index"]
        + bounds.get("setup_transit_s", 0.0)
    )
    travel_lb = (
        bounds["scan_travel_lower_bound_s"]
        + bounds["rotary_lower_bound_s"]
        + bounds["head_index_lower_bound_s"]
        + bounds.get("setup_transit_lower_bound_s", 0.0)
    )
    lb = totals["total"] - travel + travel_lb
    gap = (totals["total"] - lb) / totals["total"] if totals["total"] > 0 else 0.0
    return {"sequencing_lower_bound_s": lb, "sequencing_gap": max(gap, 0.0)}


def sequenced_time(setups, points, index, probe, times, clearance_mm, reorder=True, moves=None):
    """:func:`sequence_setups` then :func:`~gearsight.planning.schedule.time_plan`."""
    seq, bounds = sequence_setups(setups, points, index, probe, times, reorder, moves, clearance_mm)
    totals, counts, when = time_plan(seq, points, index, probe, times, clearance_mm)
    bounds["setup_transit_s"] = setup_transit_time(seq, points, index, probe, times, clearance_mm)
    return seq, totals, counts, when, {**bounds, **sequencing_bound(totals, bounds)}


def total_time_bound(
    points: InspectionPoints,
    rows_of: list[NDArray[np.int64]],
    measured: NDArray[np.bool_],
    fixed_ok: NDArray[np.bool_],
    cover_bound: float,
    largest_setup_cost: float,
    times: MachineTimes,
    clearance_mm: float,
) -> float:
    """Proven lower bound on the total time of any plan of the candidate setups (s).

    Every plan that measures the scans ``measured`` from the cover's candidate
    setups takes at least

    * ``cover_bound - c_table``: its head changes and table moves (the cover's
      proven bound on ``head_index_s`` per head position plus the least rotary
      index time ``c_table`` per setup; the first setup may need no table move);
    * ``S_min`` retract-and-approach moves, one per setup (counted with the
      scan entries below), with
      ``S_min = ceil(cover_bound / (head_index_s + largest_setup_cost))``: a
      plan of S setups has at most S head positions, so its cover cost is at
      most ``S (head_index_s + largest_setup_cost)``;
    * each scan's own time: sampling, and for a scan that a fixed table angle
      can serve, ``max(sampling, CMM move along the profile)``, which does not
      depend on the setup (the probe path is the profile moved rigidly). A
      scan measured by a rotary scan has the rest of its time in its setup cost;
    * each scan is entered either by the retract-and-approach of its setup or
      by a CMM move from the end of another scan of the same setup. Distances
      between scans at one setup are those of the gear frame (a rigid motion),
      so that move takes at least ``m_j``, the time to the nearest end of any
      other scan. A plan with S setups starts S scans: the entry costs are at
      least the sum of ``min(retract, m_j)``, with the cheapest ``S_min``
      differences added where fewer than ``S_min`` scans choose the retract.

    Table moves beyond the least are bounded below by 0.
    """
    from scipy.spatial import cKDTree

    from gearsight.planning.timing import sampling_time

    c_table = float(rotary_index_time(1e-6, times))
    scan_time = 0.0
    scans = np.nonzero(measured)[0]
    for s in scans:
        rows = rows_of[s]
        samp = float(sampling_time(rows.size, times))
        if fixed_ok[s] and rows.size > 1:
            length = float(np.sum(np.linalg.norm(np.diff(points.position[rows], axis=0), axis=1)))
            samp = max(samp, float(cmm_move_time(length, times)))
        scan_time += samp
    per = times.head_index_s + largest_setup_cost
    s_min = math.ceil(cover_bound / per - 1e-9) if per > 0 and cover_bound > 0 else 0
    retract = 2 * float(cmm_move_time(clearance_mm, times))
    entry = 0.0
    live = [s for s in scans if rows_of[s].size]
    if len(live) > 1:
        ends = np.array([points.position[rows_of[s][k]] for s in live for k in (0, -1)])
        owner = np.repeat(np.arange(len(live)), 2)
        dist, nb = cKDTree(ends).query(ends, k=3)
        other = owner[nb] != owner[:, None]
        d_min = np.where(other, dist, np.inf).min(axis=1).reshape(-1, 2).min(axis=1)
        m = np.asarray(cmm_move_time(d_min, times), dtype=float)
        entry = float(np.sum(np.minimum(m, retract)))
        forced = s_min - int(np.count_nonzero(m >= retract))
        if forced > 0:
            extra = np.sort(retract - m[m < retract])[:forced]
            entry += float(np.sum(extra))
    elif live:
        entry = retract
    return max(cover_bound - c_table, 0.0) + entry + scan_time
