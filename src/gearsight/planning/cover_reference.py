"""Reference and heuristic cover solvers: brute force, CP-SAT and greedy.

:func:`solve_cover_bruteforce` enumerates the head-index subsets (the slow obviously
correct reference for tests), :func:`solve_cover_cpsat` is a second exact solver
(OR-Tools, optional) and :func:`greedy_cover` the heuristic fallback of
:func:`gearsight.planning.cover.solve_cover` when no incumbent is found in time.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike

from gearsight.planning.cover_model import CoverInstance, CoverSolution, _finish


# -------------------------------------------------------------- brute force
def solve_cover_bruteforce(
    cover: ArrayLike | sp.spmatrix | sp.sparray,
    setup_cost: ArrayLike,
    setup_group: ArrayLike,
    group_cost: ArrayLike,
    *,
    time_limit: float | None = None,
    max_setups: int = 20,
) -> CoverSolution:
    """Solve by exhaustive search over all subsets of setups (the reference).

    The groups opened are determined by the subset (opening a group without
    using it never helps since costs are non-negative), so this enumerates
    every pair (groups, setups) that can be optimal. No reduction is applied.

    Parameters
    ----------
    cover, setup_cost, setup_group, group_cost
        As for :func:`solve_cover`.
    time_limit : float, optional
        Ignored (accepted for a uniform signature).
    max_setups : int, optional
        Refuse instances with more setups (``2**m`` subsets are scanned).

    Returns
    -------
    CoverSolution
        With ``method="bruteforce"``, ``status="optimal"``,
        ``dual_bound == objective`` and ``gap == 0``. Among equal-cost optima
        the subset with the smallest bitmask (setup ``j`` = bit ``j``) wins.

    Raises
    ------
    ValueError
        If ``m > max_setups``.
    """
    del time_limit
    inst = CoverInstance.build(cover, setup_cost, setup_group, group_cost)
    m = inst.m
    if m > max_setups:
        raise ValueError(f"brute force limited to {max_setups} setups, got {m}")
    need = inst.coverable
    a = inst.cover[:, need].astype(np.int32)
    onehot = np.zeros((m, inst.g), dtype=np.int32)
    onehot[np.arange(m), inst.setup_group] = 1
    best_cost, best_mask = math.inf, -1
    total = 1 << m
    chunk = 1 << 14
    bits = np.arange(m, dtype=np.int64)
    for start in range(0, total, chunk):
        masks = np.arange(start, min(total, start + chunk), dtype=np.int64)
        inc = ((masks[:, None] >> bits[None, :]) & 1).astype(np.int32)  # (k, m)
        feasible = np.all(inc @ a > 0, axis=1) if a.shape[1] else np.ones(masks.size, bool)
        if not feasible.any():
            continue
        opened = (inc @ onehot) > 0
        cost = inc @ inst.setup_cost + opened @ inst.group_cost
        cost = np.where(feasible, cost, np.inf)
        k = int(np.argmin(cost))  # first minimum = smallest mask in this chunk
        if cost[k] < best_cost:
            best_cost, best_mask = float(cost[k]), int(masks[k])
    chosen = np.array([j for j in range(m) if best_mask >> j & 1], dtype=np.int64)
    sol = _finish(
        inst,
        chosen,
        lp_bound=math.nan,
        dual_bound=math.nan,
        status="optimal",
        method="bruteforce",
        solver_objective=best_cost,
    )
    return _replace(sol, dual_bound=sol.objective, gap=0.0)


def _replace(sol: CoverSolution, **kw) -> CoverSolution:
    from dataclasses import replace

    return replace(sol, **kw)


# ------------------------------------------------------------------ CP-SAT
def solve_cover_cpsat(
    cover: ArrayLike | sp.spmatrix | sp.sparray,
    setup_cost: ArrayLike,
    setup_group: ArrayLike,
    group_cost: ArrayLike,
    *,
    time_limit: float | None = None,
    cost_scale: float = 1e6,
    work_limit: float | None = None,
    warm_start: bool | str = False,
) -> CoverSolution:
    """Cross-check solver, and the deterministic one: the same ILP with OR-Tools CP-SAT.

    CP-SAT needs integer coefficients, so every cost is scaled by
    ``cost_scale`` and rounded to the nearest integer (default: seconds to
    microseconds). The solution is then re-evaluated with the real costs.
    Its real objective is within ``(k1 + k2) * 0.5 / cost_scale`` of the true
    optimum, where ``k1`` and ``k2`` are the numbers of cost terms (setups
    plus groups) in the CP-SAT and in a true optimal solution; costs that
    are multiples of ``1 / cost_scale`` are solved exactly. The reported
    ``dual_bound`` is CP-SAT's integer bound divided by ``cost_scale`` minus
    that rounding slack, so it stays a valid bound for the real costs.

    Parameters
    ----------
    cover, setup_cost, setup_group, group_cost
        As for :func:`solve_cover`.
    time_limit : float, optional
        CP-SAT ``max_time_in_seconds`` (wall clock: not reproducible when hit).
    cost_scale : float, optional
        Scale factor applied before rounding the costs to integers.
    work_limit : float, optional
        CP-SAT ``max_deterministic_time``: a work budget in CP-SAT's
        deterministic time units. With one worker and a fixed seed the search
        is deterministic, so the same input gives the same solution whether
        or not the budget is hit (status ``"work_limit"`` when it is).
    warm_start : bool or "lp"
        Hint the :func:`greedy_cover` solution to CP-SAT; it is also returned
        (with CP-SAT's bound) if CP-SAT stops before it finds a solution.
        ``"lp"``: hint the better of it and
        :func:`gearsight.planning.warm_start.lp_rounded_cover` (an experiment,
        ``docs/scaling.md`` section 7.6).

    Returns
    -------
    CoverSolution
        With ``method="cpsat"``.

    Raises
    ------
    ImportError
        If OR-Tools is not installed.
    ValueError
        If the scaled costs overflow the safe integer range.
    RuntimeError
        If CP-SAT reports anything but OPTIMAL/FEASIBLE.
    """
    from ortools.sat.python import cp_model

    inst = CoverInstance.build(cover, setup_cost, setup_group, group_cost)
    m, g = inst.m, inst.g
    ci = np.rint(inst.setup_cost * cost_scale)
    hi = np.rint(inst.group_cost * cost_scale)
    if ci.sum() + hi.sum() >= 2.0**52:
        raise ValueError("scaled costs too large for exact integer arithmetic; lower cost_scale")
    model = cp_model.CpModel()
    x = [model.new_bool_var(f"x{j}") for j in range(m)]
    y = [model.new_bool_var(f"y{k}") for k in range(g)]
    for s in np.flatnonzero(inst.coverable):
        model.add_bool_or([x[j] for j in np.flatnonzero(inst.cover[:, s])])
    for j in range(m):
        model.add_implication(x[j], y[int(inst.setup_group[j])])
    model.minimize(
        sum(int(ci[j]) * x[j] for j in range(m)) + sum(int(hi[k]) * y[k] for k in range(g))
    )
    hint = None
    if warm_start:
        hint = greedy_cover(inst.cover, inst.setup_cost, inst.setup_group, inst.group_cost)
        if warm_start == "lp":  # the better of the greedy and the LP-rounded cover
            from gearsight.planning.warm_start import lp_rounded_cover

            lp = lp_rounded_cover(inst.cover, inst.setup_cost, inst.setup_group, inst.group_cost)
            hint = lp if lp.objective < hint.objective - 1e-12 else hint
        used = set(int(j) for j in hint.setups)
        for j in range(m):
            model.add_hint(x[j], j in used)
        groups = set(int(inst.setup_group[j]) for j in used)
        for k in range(g):
            model.add_hint(y[k], k in groups)
    solver = cp_model.CpSolver()
    solver.parameters.num_workers = 1
    solver.parameters.random_seed = 0
    if time_limit is not None:
        solver.parameters.max_time_in_seconds = float(time_limit)
    if work_limit is not None:
        solver.parameters.max_deterministic_time = float(work_limit)
        solver.parameters.linearization_level = 2  # LP-based bounds
    st = solver.solve(model)
    limit = "work_limit" if work_limit is not None else "time_limit"
    slack = 0.5 * (m + g) / cost_scale
    if st == cp_model.OPTIMAL:
        status = "optimal"
    elif st == cp_model.FEASIBLE:
        status = limit
    elif st == cp_model.UNKNOWN and hint is not None:  # stopped before any solution
        bound = max(0.0, solver.best_objective_bound / cost_scale - slack)
        return _replace(
            hint, status=limit, method="cpsat+greedy", dual_bound=bound, gap=_gap(hint, bound)
        )
    else:
        raise RuntimeError(f"CP-SAT failed: {solver.status_name(st)}")
    chosen = np.array([j for j in range(m) if solver.boolean_value(x[j])], dtype=np.int64)
    bound = max(0.0, solver.best_objective_bound / cost_scale - slack)
    return _finish(
        inst,
        chosen,
        lp_bound=math.nan,
        dual_bound=bound,
        status=status,
        method="cpsat",
        solver_objective=solver.objective_value / cost_scale,
    )


def _gap(sol: CoverSolution, bound: float) -> float:
    return 0.0 if sol.objective <= 0 else max(0.0, (sol.objective - bound) / sol.objective)


# ------------------------------------------------------------------ greedy
def greedy_cover(
    cover: ArrayLike | sp.spmatrix | sp.sparray,
    setup_cost: ArrayLike,
    setup_group: ArrayLike,
    group_cost: ArrayLike,
    *,
    time_limit: float | None = None,
) -> CoverSolution:
    """Classic greedy heuristic, followed by removal of redundant setups.

    At each step the setup with the smallest ratio *incremental cost / newly
    covered items* is taken, where the incremental cost is ``c_j`` plus
    ``h_g(j)`` if its group is not open yet (ties: lowest index). Afterwards
    setups whose removal keeps every item covered are dropped, in order of
    decreasing setup cost. The result is feasible, so its objective is an upper
    bound on the optimum.

    Parameters
    ----------
    cover, setup_cost, setup_group, group_cost
        As for :func:`solve_cover`.
    time_limit : float, optional
        Ignored (accepted for a uniform signature).

    Returns
    -------
    CoverSolution
        With ``method="greedy"``, ``status="heuristic"`` and NaN bounds/gap.
    """
    del time_limit
    inst = CoverInstance.build(cover, setup_cost, setup_group, group_cost)
    a = inst.cover
    c, grp, h = inst.setup_cost, inst.setup_group, inst.group_cost
    uncovered = inst.coverable.copy()
    opened = np.zeros(inst.g, dtype=bool)
    chosen: list[int] = []
    rows = sp.csr_array(a).astype(np.int64)  # exact integer gains, no dense int64 copy
    while uncovered.any():
        gain = rows @ uncovered.astype(np.int64)
        inc = c + np.where(opened[grp], 0.0, h[grp])
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(gain > 0, inc / np.maximum(gain, 1), np.inf)
        j = int(np.argmin(ratio))
        chosen.append(j)
        opened[grp[j]] = True
        uncovered &= ~a[j]
    # redundancy elimination
    sel = set(chosen)
    for j in sorted(chosen, key=lambda k: (-c[k], k)):
        rest = sorted(sel - {j})
        covered = a[rest].any(axis=0) if rest else np.zeros(inst.n, dtype=bool)
        if not np.any(inst.coverable & ~covered):
            sel.discard(j)
    return _finish(
        inst,
        np.array(sorted(sel), dtype=np.int64),
        lp_bound=math.nan,
        dual_bound=math.nan,
        status="heuristic",
        method="greedy",
        compute_gap=False,
    )
