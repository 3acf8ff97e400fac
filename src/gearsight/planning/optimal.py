"""The ``"optimal"`` method: exact weighted cover of the candidate setups, then sequencing.

One idea from windows to a timed plan: candidate setups per index class
(:mod:`~gearsight.planning.candidates`), the cover ILP with its proven bound and
certificates, rotary scans for what no fixed angle serves, and the schedule
(:mod:`~gearsight.planning.schedule`).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from gearsight.geometry.gear import Gear
from gearsight.geometry.points import InspectionPoints
from gearsight.planning.candidates import (
    _class_members,
    _common_arc,
    _csr,
    _dominated,
    _reduce_cover,
    _solve_reduced,
    arcs_containing,
    candidate_angles,
    scan_windows,
)
from gearsight.planning.cover import solve_cover
from gearsight.planning.cover_model import OBJ_ATOL
from gearsight.planning.cover_symmetric import (
    class_pattern,
    counting_bound,
    expand_rows,
    forward_dominated,
    quotient_lp,
    rep_scan_windows,
    rep_windows,
    seen_by_any,
    tooth_orbits,
)
from gearsight.planning.plan_model import (
    Plan,
    PlanOptions,
    Setup,
    _settings,
)
from gearsight.planning.schedule import _rotary_scan_setup, _scan_rows, _sequence
from gearsight.planning.sequence import sequenced_time, total_time_bound
from gearsight.planning.timing import (
    MachineTimes,
    rotary_index_time,
    rotary_scan_time,
    sampling_time,
)
from gearsight.planning.unreachable import _unreachable
from gearsight.sight.head import IndexPositions
from gearsight.sight.probe import Probe
from gearsight.sight.windows import (
    TWO_PI,
    IntervalSet,
    Windows,
    compute_windows,
)


def _pick_member(members: NDArray, w: Windows, angles: NDArray, index: IndexPositions) -> int:
    """The class member whose table angles start closest to omega = 0.

    Members differ only by a rotation about the table axis, so they serve the
    same scans at angles shifted by their index shift; the cover is the same.
    """
    if angles.size == 0:
        return int(members[0])
    rep = members[0]
    best, best_d = int(rep), math.inf
    for i in members:
        sh = w.index_shift[i] - w.index_shift[rep]
        d = float(np.min(np.abs((angles + sh + math.pi) % TWO_PI - math.pi)))
        if d < best_d - 1e-12:
            best, best_d = int(i), d
    return best


def plan_optimal(
    gear: Gear,
    points: InspectionPoints,
    index: IndexPositions,
    probe: Probe,
    times: MachineTimes,
    options: PlanOptions,
    windows: Windows | None = None,
    progress=None,
    moves=None,
) -> Plan:
    """Exact cover plan (``method="optimal"``).

    Index positions that are rotations of each other about the table axis (an
    index class) serve exactly the same scans, at table angles shifted by the
    rotation, so the cover is solved over index classes: one group per class,
    one column per candidate angle of the class representative
    (``docs/stabbing.md``). The cost is ``head_index_s`` per head position used
    plus the least rotary index time per table position. When HiGHS does not
    prove optimality (time limit), two certificates bound the gap: the fewest
    setups with head positions free (a lower bound ``head_index_s + S* t_rot``
    on any plan) and the best single head position (an upper bound).
    ``moves`` (:class:`gearsight.planning.moves.SetupMoves`) checks the CMM
    moves within setups in the 3D scene while they are sequenced.
    """
    w = windows if windows is not None else compute_windows(gear, points, index, probe)
    rows_of = _scan_rows(points)
    n_scans = points.scans.shape[0]
    members = _class_members(w)
    classes = sorted(members)
    cover_rows, cost, group, meta = [], [], [], []
    n_dominated = 0  # fixed candidates dominated within their class (see _dominated)
    c_table = float(rotary_index_time(1e-6, times))  # every setup needs at least one table move
    seen_by = np.zeros(len(points), bool)
    fixed_ok = np.zeros(n_scans, bool)
    sws: dict[int, IntervalSet] = {}
    ivs: dict[int, IntervalSet] = {}
    orb = tooth_orbits(points, w, gear.teeth, gear.pitch_angle) if options.symmetry else None
    if orb is None:
        for c in classes:
            ivs[c] = w.for_index(int(members[c][0]))
            seen_by |= ivs[c].counts > 0
    else:  # every point's windows are never built at once: tooth 1's suffice
        seen_by = seen_by_any(w)
    # points no index position sees are reported; their scans are measured without them
    rows_of = [r[seen_by[r]] for r in rows_of]
    orbit_group: list[int] = []  # per orbit of fixed setups: its group
    n_fixed = 0  # fixed setups from the orbits
    orbit_counts: list[NDArray] = []  # per orbit: scans of each class it serves (cnt[o, S])
    for gi, c in enumerate(classes):
        if orb is not None:  # one tooth's candidates give every tooth's (cover_symmetric)
            sw0 = rep_scan_windows(orb, rep_windows(w, int(members[c][0]), orb.rep_points), seen_by)
            cand, pat = class_pattern(sw0, orb)
            fixed_ok[orb.orbit_scan[pat.any(axis=(0, 1))]] = True
            keep = ~forward_dominated(cand, pat, orb.pitch)
            n_dominated += int(np.count_nonzero(~keep)) * orb.n_teeth
            cand, pat = cand[keep], pat[keep]
            rows = expand_rows(pat, orb, n_scans)
            cover_rows.append(rows)
            cost += [c_table] * rows.shape[0]
            group += [gi] * rows.shape[0]
            n = orb.n_teeth
            meta += [
                ("fixed", c, float((cand[o] + k * orb.pitch) % TWO_PI))
                for o in range(cand.size)
                for k in range(n)
            ]
            orbit_group += [gi] * cand.size
            n_fixed += rows.shape[0]
            orbit_counts += list(pat.sum(axis=1))
            if progress:
                progress(gi + 1, len(classes))
            continue
        iv = ivs[c]
        sw = scan_windows(points, iv, seen_by)
        sws[c] = sw
        cand = candidate_angles(sw)
        if cand.size:
            cov = arcs_containing(sw, cand)
            # one per coverage set (rows packed into bits: the same rows, less to sort)
            _, first = np.unique(np.packbits(cov, axis=1), axis=0, return_index=True)
            first = np.sort(first)
            # a candidate dominated within its class is dropped by the cover's own
            # reduction; dropping it here keeps the cover matrix small
            dominated = _dominated(_csr(cov[first]), np.full(first.size, c_table), True)
            n_dominated += int(np.count_nonzero(dominated))
            first = first[~dominated]
            cover_rows.append(cov[first])
            cost += [c_table] * first.size
            group += [gi] * first.size
            meta += [("fixed", c, float(cand[k])) for k in first]
            fixed_ok |= cov.any(axis=0)
        if progress:
            progress(gi + 1, len(classes))
    # synchronised rotary scans for scans that no fixed table angle serves
    if options.rotary_scans and not fixed_ok.all() and not ivs:
        ivs = {c: w.for_index(int(members[c][0])) for c in classes}
    if options.rotary_scans:
        for s in np.nonzero(~fixed_ok)[0]:
            rows = rows_of[s]
            if rows.size == 0:
                continue
            widths = []
            for c in classes:
                iv = ivs[c]
                if np.all(iv.counts[rows] > 0):
                    width = sum(float(np.sum(np.diff(iv.row(int(p)), axis=1))) for p in rows)
                    widths.append((width, c))
            for _, c in sorted(widths, reverse=True)[: options.max_rotary_candidates]:
                st = _rotary_scan_setup(points, ivs[c], rows, int(members[c][0]))
                if st is None:
                    continue
                sweep = float(np.sum(np.abs(np.diff(np.unwrap(st.point_omega)))))
                row = np.zeros(n_scans, bool)
                row[s] = True
                cover_rows.append(row[None, :])
                cost.append(
                    c_table
                    + float(rotary_scan_time(sweep, rows.size, times))
                    - float(sampling_time(rows.size, times))
                )
                group.append(classes.index(c))
                meta.append(("rotary", c, st))
    del ivs  # the per-class windows are not needed past here: free them before the cover
    cover = _stack_rows(cover_rows, n_scans)  # empties cover_rows
    cost_a = np.array(cost)
    group_a = np.array(group, dtype=np.int64)
    g_cost = np.full(len(classes), times.head_index_s)
    symmetric = orb is not None and n_fixed == cost_a.size  # rotary scans break the orbits
    sym = _symmetric_bounds(orbit_group, orbit_counts, c_table, g_cost, orb) if symmetric else {}
    packed = np.packbits(cover, axis=1)  # 1 bit per entry from here on
    sparse = _csr(cover)
    del cover  # the reduction works on the sparse rows: the dense matrix is not held beside them
    kept_s, kept_i = _reduce_cover(sparse, cost_a, group_a)
    if kept_i.size == 0:  # nothing to cover
        del sparse
        cover = np.unpackbits(packed, axis=1, count=n_scans).view(bool)
        sol, sol_setups = _solve_reduced(cover, cost_a, group_a, g_cost, options.time_limit_s)
        del cover
    else:
        reduced = sparse[kept_s][:, kept_i].toarray() != 0  # = cover[np.ix_(kept_s, kept_i)]
        del sparse
        met, found = _meets_bound(reduced, cost_a[kept_s], group_a[kept_s], g_cost, sym, options)
        if met is not None:  # the greedy cover meets the proven bound: optimal, no ILP
            sol = met
        elif options.work_limit is None:
            sol = solve_cover(
                reduced, cost_a[kept_s], group_a[kept_s], g_cost, time_limit=options.time_limit_s
            )
        else:  # deterministic: the same plan whether or not the work limit is hit
            sol = deterministic_cover(reduced, cost_a[kept_s], group_a[kept_s], g_cost, options)
        if found is not None and sol.status != "optimal" and found.objective < sol.objective:
            # a limit was hit and the symmetric step's cover is better: keep it, with the bound
            sol = replace(
                found,
                status=sol.status,
                method="kept",
                lp_bound=sol.lp_bound,
                dual_bound=sol.dual_bound,
                gap=_gap(found.objective, float(np.nanmax([sol.dual_bound, sol.lp_bound, 0.0]))),
            )
        sol_setups = kept_s[sol.setups]
        del reduced
    proven = sol.status == "optimal" and sol.gap <= 1e-9
    certificate = (
        {"lower_bound_s": float(sol.dual_bound), "best_single_head_position_s": math.nan}
        if proven or options.work_limit is not None
        else _certificates(
            np.unpackbits(packed, axis=1, count=n_scans).view(bool),
            cost_a,
            group_a,
            len(classes),
            times,
            options,
        )
    )
    # chosen setups, moved onto the best member of their class
    by_class: dict[int, list] = {}
    for j in sol_setups:
        by_class.setdefault(meta[j][1], []).append(j)
    chosen = []
    for c, js in by_class.items():
        angles = np.array([meta[j][2] for j in js if meta[j][0] == "fixed"])
        i = _pick_member(members[c], w, angles, index)
        sh = float(w.index_shift[i] - w.index_shift[members[c][0]])
        for j in js:
            kind, _, x = meta[j]
            if kind == "fixed":
                chosen.append(
                    Setup(
                        index=i,
                        table_angle=(x + sh) % TWO_PI,
                        kind="fixed",
                        scans=list(np.nonzero(np.unpackbits(packed[j], count=n_scans))[0]),
                        points=np.zeros(0, np.int64),
                        point_omega=np.zeros(0),
                    )
                )
            else:
                chosen.append(
                    Setup(
                        index=i,
                        table_angle=(x.table_angle + sh) % TWO_PI,
                        kind="rotary_scan",
                        scans=x.scans,
                        points=x.points,
                        point_omega=(x.point_omega + sh) % TWO_PI,
                    )
                )
    seq = _sequence(chosen, index)
    done = np.zeros(n_scans, bool)
    final = []
    sw_of: dict[int, IntervalSet] = {}
    for s in seq:
        scans = [sc for sc in s.scans if not done[sc]]
        if not scans:
            continue
        done[scans] = True
        if s.kind == "fixed":
            if s.index not in sw_of:
                sw_of[s.index] = scan_windows(points, w.for_index(s.index), seen_by)
            lo, hi = _common_arc(sw_of[s.index], scans, s.table_angle)
            om = (0.5 * (lo + hi)) % TWO_PI  # centre of the common arc: largest margin
            pts = np.concatenate([rows_of[sc] for sc in scans])
            s = Setup(
                index=s.index,
                table_angle=float(om),
                kind="fixed",
                scans=scans,
                points=pts,
                point_omega=np.full(pts.size, om),
                arc=(lo % TWO_PI, hi - lo),
            )
        final.append(s)
    final = _sequence(final, index)
    unreach = _unreachable(gear, points, index, probe, done, rows_of, seen_by)
    final, totals, counts, when, seq = sequenced_time(
        final, points, index, probe, times, options.clearance_mm, options.sequence, moves
    )
    if sym:  # the symmetric bounds hold for every cover: part of the certified lower bound
        certificate["lower_bound_s"] = max(certificate["lower_bound_s"], sym["bound_s"])
    best_bound = max(float(sol.dual_bound), certificate["lower_bound_s"])
    obj = float(sol.objective)
    total_lb = total_time_bound(
        points,
        rows_of,
        done,
        fixed_ok,
        best_bound,
        float(cost_a.max(initial=0.0)),
        times,
        options.clearance_mm,
    )
    if sol.method == "greedy":
        solver = "greedy cover meeting the tooth-symmetry lower bound (no integer programme)"
    elif sol.method == "single":
        one = "scipy.optimize.milp (HiGHS)" if options.work_limit is None else "OR-Tools CP-SAT"
        solver = f"{one} on one head position, meeting the tooth-symmetry lower bound"
    elif options.work_limit is None:
        solver = "scipy.optimize.milp (HiGHS)"
    else:
        solver = (
            f"OR-Tools CP-SAT, deterministic work limit {options.work_limit:g}, greedy warm start"
        )
    if sol.method == "kept":
        solver += "; the symmetric step's cover kept, better than the incumbent"
    opt = {
        "solver": solver,
        "status": sol.status,
        "objective": "head positions x head_index_s + table positions x least rotary index time",
        "cover_objective_s": obj,
        "lp_bound_s": float(sol.lp_bound),
        "dual_bound_s": float(sol.dual_bound),
        **certificate,
        "gap": 0.0 if obj <= 0 else max(0.0, (obj - best_bound) / obj),
        "candidates": int(packed.shape[0]) + n_dominated,
        "index_classes": len(classes),
        **seq,
        "total_lower_bound_s": total_lb,
        "total_gap": _gap(totals["total"], total_lb),
    }
    if sym:
        opt["tooth_symmetry"] = {k: v for k, v in sym.items() if k not in ("bound_s", "single")}
    return Plan("optimal", final, unreach, totals, counts, opt, when, _settings(options))


def _symmetric_bounds(orbit_group, orbit_counts, c_table, g_cost, orb) -> dict:
    """Quotient LP and counting bounds of the symmetric cover (``cover_symmetric``), s."""
    counts = np.array(orbit_counts, dtype=np.int64).reshape(-1, orb.n_classes)
    ogroup = np.array(orbit_group, dtype=np.int64)
    ocost = np.full(counts.shape[0], c_table)
    lp = quotient_lp(counts, ocost, ogroup, g_cost, orb.n_teeth)
    count, single = counting_bound(counts, ocost, ogroup, g_cost, orb.n_teeth)
    return {
        "teeth": orb.n_teeth,
        "scan_classes": orb.n_classes,
        "orbits": int(counts.shape[0]),
        "quotient_lp_bound_s": max(0.0, lp - OBJ_ATOL),
        "counting_bound_s": count,
        "bound_s": max(0.0, lp - OBJ_ATOL, count),
        "single": single,
    }


def _meets_bound(cover, cost, group, group_cost, sym, options, max_single: int = 3):
    """A cover that meets the symmetric bound, so is optimal (else None), and the best found.

    First the greedy cover; then, while it misses the bound, the exact cover
    by one head position alone (a much smaller programme), for the positions
    whose own counting bound is lowest (at most ``max_single``), each only if
    its bound is below the best cover so far. That programme is solved as the
    main one would be: HiGHS within ``options.time_limit_s``, or CP-SAT within
    the deterministic ``options.work_limit``; only a proven optimum is used, so
    with a work limit the result does not depend on the clock.
    """
    from dataclasses import replace

    from gearsight.planning.cover import greedy_cover
    from gearsight.planning.cover_reference import solve_cover_cpsat

    if not sym:
        return None, None
    bound = sym["bound_s"]
    tol = OBJ_ATOL + 1e-9 * abs(bound)
    best = greedy_cover(cover, cost, group, group_cost)
    for gid in sorted(sym["single"], key=lambda g: (sym["single"][g], g))[:max_single]:
        if best.objective <= bound + tol or sym["single"][gid] >= best.objective - tol:
            break
        rows = np.flatnonzero(group == gid)
        args = (cover[rows], cost[rows], np.zeros(rows.size, np.int64), group_cost[gid : gid + 1])
        if options.work_limit is None:  # reduced in bounded memory first (candidates)
            one, picked = _solve_reduced(*args, options.time_limit_s)
            one = replace(one, setups=picked)
        else:
            _require_ortools()
            one = solve_cover_cpsat(*args, work_limit=options.work_limit, warm_start=True)
        if one.status == "optimal" and one.objective < best.objective - tol:
            best = replace(one, setups=rows[one.setups], groups=np.array([gid]))
    if best.objective > bound + tol:
        return None, best
    return replace(
        best,
        status="optimal",
        method="greedy" if best.method == "greedy" else "single",
        lp_bound=sym["quotient_lp_bound_s"],
        dual_bound=min(bound, best.objective),  # equal up to the float sums of the costs
        gap=0.0,
    ), None


def deterministic_cover(cover, cost, group, group_cost, options):
    """The cover by CP-SAT within ``options.work_limit`` (deterministic time, one worker).

    Raises
    ------
    InputError
        When OR-Tools (the ``ortools`` extra) is not installed.
    """
    from dataclasses import replace

    from gearsight.planning.cover import lp_bound, solve_cover_cpsat

    _require_ortools()
    sol = solve_cover_cpsat(
        cover, cost, group, group_cost, work_limit=options.work_limit, warm_start=True
    )
    lp = lp_bound(cover, cost, group, group_cost)
    bound = max(float(sol.dual_bound), lp)
    return replace(sol, lp_bound=lp, dual_bound=bound, gap=_gap(sol.objective, bound))


def _require_ortools() -> None:
    """Refuse ``--work-limit`` without OR-Tools (one line, exit 2)."""
    from gearsight.errors import InputError

    try:
        import ortools  # noqa: F401
    except ImportError:
        raise InputError("--work-limit", "needs OR-Tools: pip install gearsight[ortools]") from None


def _stack_rows(pieces: list[NDArray[np.bool_]], n_cols: int) -> NDArray[np.bool_]:
    """The pieces stacked, shape (total rows, n_cols); each piece is freed once copied.

    ``np.concatenate`` would hold every piece and the result at once: twice
    the cover matrix (2 x 360 MB for the 200-tooth job). Here at most one
    piece is held beside the result. ``pieces`` is left empty.
    """
    out = np.empty((sum(p.shape[0] for p in pieces), n_cols), bool)
    lo = 0
    pieces.reverse()
    while pieces:
        p = pieces.pop()
        out[lo : lo + p.shape[0]] = p
        lo += p.shape[0]
        del p
    return out


def _gap(value: float, bound: float) -> float:
    return 0.0 if value <= 0 else max(0.0, (value - bound) / value)


def _certificates(cover, cost, group, n_groups, times, options) -> dict[str, float]:
    """Lower bound with head positions free, and the best single head position."""
    free, _ = _solve_reduced(cover, cost, np.zeros_like(group), np.zeros(1), options.time_limit_s)
    lower = float(free.dual_bound) + (times.head_index_s if cover.size else 0.0)
    coverable = cover.any(axis=0)
    single = math.inf
    for g in range(n_groups):
        sel = group == g
        if sel.any() and np.array_equal(cover[sel].any(axis=0), coverable):
            one, _ = _solve_reduced(
                cover[sel],
                cost[sel],
                np.zeros(int(sel.sum()), np.int64),
                np.zeros(1),
                options.time_limit_s,
            )
            single = min(single, float(one.objective) + times.head_index_s)
    return {"lower_bound_s": lower, "best_single_head_position_s": single}
