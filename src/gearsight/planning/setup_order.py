"""The order of a plan's setups: head groups and table angles, for the least time.

The setups of a plan are grouped by head index (one head change per group);
within a group and across groups the order of the table angles costs rotary
index time, and the DMIS program's straight CMM move from one setup's last
``GOTO`` to the next one's first costs CMM time
(:func:`gearsight.planning.schedule.setup_transit_time`). :func:`order_setups`
tries, for every head group, every one-direction sweep of its table angles and
every sweep that turns back once, and chains the groups by dynamic
programming, with the groups in every order when there are at most
:data:`EXACT_GROUPS` of them. The order is exact over those candidate orders,
not over all orders: it is a heuristic, and its quality is what
:func:`rotary_bound` and the sequencing bound of
:mod:`gearsight.planning.sequence` prove (the CMM moves between setups are
bounded below by 0 there).

With the 3D scene (:class:`~gearsight.planning.setup_changes.SetupChanges`)
every change of setup in the order found is checked as ``gearsight verify``
checks it; a change that does not clear costs its route via a safe height, or
:data:`~gearsight.planning.plan_model.FORBIDDEN_S`, and the order is solved
again.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment

from gearsight.planning.plan_model import SAME_ANGLE, Setup
from gearsight.planning.setup_changes import SetupChanges
from gearsight.planning.timing import MachineTimes, cmm_move_time, rotary_index_time
from gearsight.sight.windows import TWO_PI

#: With at most this many head groups, every order of the groups is tried.
EXACT_GROUPS = 5
#: Groups of at most this many setups also try every sweep that turns back once.
TURN_BACK_SETUPS = 40

#: ``id(setup) -> (goto_in, goto_out)``: a setup's first and last ``GOTO`` points
#: (machine frame, mm, shape (3,) each), for the CMM move between setups.
Transit = Mapping[int, tuple[NDArray, NDArray]]


def _entry_exit(s: Setup) -> tuple[float, float]:
    if s.points.size:
        return float(s.point_omega[0]) % TWO_PI, float(s.point_omega[-1]) % TWO_PI
    return s.table_angle % TWO_PI, s.table_angle % TWO_PI


def _moves(a: NDArray, b: NDArray, times: MachineTimes) -> NDArray:
    """Rotary index times from angles a to angles b (0 where they are the same), any shape."""
    d = np.asarray(b, float) - np.asarray(a, float)
    same = np.abs((d + math.pi) % TWO_PI - math.pi) <= SAME_ANGLE
    return np.where(same, 0.0, np.asarray(rotary_index_time(d, times), dtype=float))


def _rotary_cost(seq: list[Setup], times: MachineTimes, start: float = 0.0) -> float:
    if not seq:
        return 0.0
    ee = np.array([_entry_exit(s) for s in seq])
    prev = np.concatenate([[start], ee[:-1, 1]])
    return float(np.sum(_moves(prev, ee[:, 0], times)))


def _group_orders(g: list[Setup]) -> list[list[int]]:
    """Candidate visiting orders of one head group's setups: sweeps, and sweeps that turn once."""
    m = len(g)
    if m <= 1:
        return [list(range(m))]
    ang = np.array([_entry_exit(s)[0] for s in g])
    srt = [int(k) for k in np.argsort(ang, kind="stable")]
    out = []
    for k in range(m):
        ccw = srt[k:] + srt[:k]
        out += [ccw, ccw[::-1]]
        if m > TURN_BACK_SETUPS:
            continue
        for turn in range(1, m - 1):  # ccw for `turn` steps, then back cw past the start
            out.append(ccw[: turn + 1] + ccw[turn + 1 :][::-1])
            cw = ccw[::-1]
            out.append(cw[: turn + 1] + cw[turn + 1 :][::-1])
    return out


def _transit_cost(seq: list[Setup], times: MachineTimes, transit: Transit | None) -> float:
    """CMM time (s) of the straight moves between consecutive setups' ``GOTO`` points.

    Setups that ``transit`` does not hold (no points) are passed over, as the
    program passes over them.
    """
    if not transit:
        return 0.0
    ends = [transit[id(s)] for s in seq if id(s) in transit]
    if len(ends) < 2:
        return 0.0
    out = np.array([e[1] for e in ends[:-1]])
    inn = np.array([e[0] for e in ends[1:]])
    return float(np.sum(cmm_move_time(np.linalg.norm(inn - out, axis=1), times)))


def _chain_groups(
    groups: list[list[Setup]],
    times: MachineTimes,
    blocked: dict | None = None,
    transit: Transit | None = None,
) -> tuple[list[Setup], float]:
    """The best chain of candidate orders, one per group in the given group order (DP).

    State: which setup ends the groups so far. Each candidate order of the next
    group costs the move from that end to its first setup plus its own moves,
    plus the extra time ``blocked[(id(s), id(t))]`` of every change from s to
    t that does not clear as the program makes it (its route via a safe
    height, or :data:`~gearsight.planning.plan_model.FORBIDDEN_S`;
    :meth:`~gearsight.planning.setup_changes.SetupChanges.extra_time`), and
    with ``transit`` the CMM move from the last ``GOTO`` of the setup before
    to the first of the next (:func:`_transit_cost`). Exact over the candidate
    orders of :func:`_group_orders`.
    """
    blocked = blocked or {}
    ends = {None: (0.0, [])}  # end setup id -> (cost, sequence)
    exit_of = {None: 0.0}
    for g in groups:
        cands = [[g[k] for k in order] for order in _group_orders(g)]
        internal = np.array([_rotary_cost(c[1:], times, _entry_exit(c[0])[1]) for c in cands])
        if blocked:
            internal += np.array([_blocked_cost(c, blocked) for c in cands])
        if transit:
            internal += np.array([_transit_cost(c, times, transit) for c in cands])
        first = np.array([_entry_exit(c[0])[0] for c in cands])
        keys = list(ends)
        prev_cost = np.array([ends[k][0] for k in keys])
        prev_exit = np.array([exit_of[k] for k in keys])
        total = prev_cost[:, None] + _moves(prev_exit[:, None], first[None, :], times)
        if transit:
            before = [_last_with_points(ends[k][1], transit) for k in keys]
            total += _transit_matrix(before, [c[0] for c in cands], times, transit)
        if blocked:
            row = {k: r for r, k in enumerate(keys)}
            firsts = np.array([id(c[0]) for c in cands])
            for (u, v), extra in blocked.items():
                if u in row:
                    total[row[u], firsts == v] += extra
        best_prev = np.argmin(total, axis=0)
        cost = total[best_prev, np.arange(len(cands))] + internal
        new: dict = {}
        for c_i, c in enumerate(cands):
            end = id(c[-1])
            if end not in new or cost[c_i] < new[end][0] - 1e-12:
                new[end] = (float(cost[c_i]), ends[keys[best_prev[c_i]]][1] + c)
                exit_of[end] = _entry_exit(c[-1])[1]
        ends = new
    cost, seq = min(ends.values(), key=lambda v: v[0])
    return seq, cost


def _transit_matrix(
    before: list[Setup | None], after: list[Setup], times: MachineTimes, transit: Transit
) -> NDArray:
    """CMM transit times (s) between setups, shape (len(before), len(after)).

    From the last ``GOTO`` of each ``before`` to the first of each ``after``;
    0 where either has no ``GOTO`` points.
    """
    nan = np.full(3, np.nan)
    out = np.array(
        [transit[id(s)][1] if s is not None and id(s) in transit else nan for s in before]
    )
    inn = np.array([transit[id(s)][0] if id(s) in transit else nan for s in after])
    d = np.linalg.norm(inn[None, :, :] - out[:, None, :], axis=2)
    t = np.asarray(cmm_move_time(np.nan_to_num(d), times), dtype=float)
    return np.where(np.isnan(d), 0.0, t)


def _last_with_points(seq: list[Setup], transit: Transit) -> Setup | None:
    """The last setup of ``seq`` that has ``GOTO`` points (in ``transit``), else None."""
    return next((s for s in reversed(seq) if id(s) in transit), None)


def _blocked_cost(seq: list[Setup], blocked: dict) -> float:
    """The extra time (s) of the changes of ``seq`` that ``blocked`` holds."""
    return sum(blocked.get((id(s), id(t)), 0.0) for s, t in zip(seq[:-1], seq[1:], strict=True))


def _order_cost(seq: list[Setup], times: MachineTimes, transit: Transit | None = None) -> float:
    """Head-change, rotary index and (with ``transit``) CMM transit time of an order (s)."""
    changes = sum(1 for k, s in enumerate(seq) if k == 0 or s.index != seq[k - 1].index)
    return (
        changes * times.head_index_s + _rotary_cost(seq, times) + _transit_cost(seq, times, transit)
    )


#: Most rounds of :func:`order_setups` that re-solve after finding changes that do not clear.
MAX_CHANGE_ROUNDS = 50


def order_setups(
    setups: list[Setup],
    times: MachineTimes,
    changes: SetupChanges | None = None,
    transit: Transit | None = None,
) -> list[Setup]:
    """Setups grouped by head index, in the group and table order of the least time.

    The given order is kept unless a faster one (head changes plus rotary
    index time, plus with ``transit`` the CMM moves between the setups'
    ``GOTO`` points, :data:`Transit`) is found. With ``changes`` (the 3D scene,
    :class:`~gearsight.planning.setup_changes.SetupChanges`) every setup
    change of the order found is checked as ``gearsight verify`` checks it,
    lazily: a change that does not clear as the program makes it costs the
    extra time of its route via a safe height, or
    :data:`~gearsight.planning.plan_model.FORBIDDEN_S` when none clears, and
    the orders are solved again until the best one holds only changes whose
    cost is known (unchecked changes cost 0 extra, never more than checked
    ones), or after :data:`MAX_CHANGE_ROUNDS` rounds.
    """
    groups: dict[int, list[Setup]] = {}
    for s in setups:
        groups.setdefault(s.index, []).append(s)
    keys = list(groups)
    blocked: dict = {}
    known: set = set()
    for _ in range(MAX_CHANGE_ROUNDS):
        perms = itertools.permutations(keys) if len(keys) <= EXACT_GROUPS else [tuple(keys)]
        best = setups
        best_c = _order_cost(setups, times, transit) + _blocked_cost(setups, blocked)
        for perm in perms:
            seq, _ = _chain_groups([groups[i] for i in perm], times, blocked, transit)
            c = _order_cost(seq, times, transit) + _blocked_cost(seq, blocked)
            if c < best_c - 1e-9:
                best, best_c = seq, c
        if changes is None:
            return best
        pairs = zip(best[:-1], best[1:], strict=True)
        new = [(s, t) for s, t in pairs if (id(s), id(t)) not in known]
        if not new:
            return best
        dearer = False
        for s, t in new:
            known.add((id(s), id(t)))
            extra = changes.extra_time(s, t, times)
            if extra > 0:
                blocked[(id(s), id(t))] = extra
                dearer = True
        if not dearer:  # every change of the best order costs what was assumed: still best
            return best
    return best


def rotary_bound(setups: list[Setup], times: MachineTimes) -> float:
    """Lower bound of the rotary index time over all orders of ``setups`` (s).

    Assignment relaxation of the path from omega = 0 through every setup.
    """
    n = len(setups)
    if n == 0:
        return 0.0
    ee = np.array([_entry_exit(s) for s in setups])
    c = np.zeros((n + 1, n + 1))
    c[0, 1:] = _moves(np.zeros(n), ee[:, 0], times)
    c[1:, 1:] = _moves(ee[:, 1][:, None], ee[:, 0][None, :], times)
    np.fill_diagonal(c, 1e18)
    r, k = linear_sum_assignment(c)
    return float(c[r, k].sum())


# ---------------------------------------------------------------------------
# the whole plan


def transit_bound(setups: list[Setup], times: MachineTimes, transit: Transit) -> float:
    """Lower bound of the CMM moves between setups over all orders of ``setups`` (s).

    Assignment relaxation of the path through every setup with ``GOTO``
    points, from and back to a free start (the first setup is entered from
    wherever the machine is, at no cost, as :func:`~gearsight.planning.schedule.time_plan`
    counts it): the path and the free edge back form a cycle, which is an
    assignment without fixed points, so the cheapest assignment is no dearer.
    Routes via a safe height are bounded below by their plain move.
    """
    live = [s for s in setups if id(s) in transit]
    n = len(live)
    if n < 2:
        return 0.0
    out = np.array([transit[id(s)][1] for s in live])
    inn = np.array([transit[id(s)][0] for s in live])
    c = np.zeros((n + 1, n + 1))
    d = np.linalg.norm(inn[None, :, :] - out[:, None, :], axis=2)
    c[1:, 1:] = np.asarray(cmm_move_time(d, times), dtype=float)
    np.fill_diagonal(c, 1e18)
    r, k = linear_sum_assignment(c)
    return float(c[r, k].sum())
