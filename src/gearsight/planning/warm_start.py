"""An LP-rounded cover: a feasible incumbent from the LP relaxation, to warm-start CP-SAT.

The LP relaxation of the cover ILP (``docs/stabbing.md``; variables ``x_j``
per setup and ``y_g`` per head position, ``x_j <= y_g``) is solved with HiGHS
(no limit, deterministic). Its setups are then taken in decreasing ``x_j``
(ties: lowest index) while each covers an item not yet covered, until every
coverable item is; then, as in :func:`gearsight.planning.cover_reference.greedy_cover`,
setups whose removal keeps every item covered are dropped in order of
decreasing setup cost. The result is feasible, so its cost is an upper bound.

Whether it helps is measured in ``docs/scaling.md`` (section 7.6): CP-SAT
within a work limit from this hint against the greedy hint.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike
from scipy.optimize import Bounds, LinearConstraint, milp

from gearsight.planning.cover_model import CoverInstance, CoverSolution, _finish


def lp_rounded_cover(
    cover: ArrayLike | sp.spmatrix | sp.sparray,
    setup_cost: ArrayLike,
    setup_group: ArrayLike,
    group_cost: ArrayLike,
) -> CoverSolution:
    """The LP-rounded cover of the module docstring.

    Parameters
    ----------
    cover, setup_cost, setup_group, group_cost
        As for :func:`gearsight.planning.cover.solve_cover`: (m, n) bool,
        (m,) s, (m,) int, (g,) s.

    Returns
    -------
    CoverSolution
        With ``method="lp-rounded"``, ``status="heuristic"``, ``lp_bound`` the
        LP optimum (s).
    """
    inst = CoverInstance.build(cover, setup_cost, setup_group, group_cost)
    m = inst.m
    items = np.flatnonzero(inst.coverable)
    if items.size == 0:
        return _finish(
            inst,
            np.zeros(0, np.int64),
            lp_bound=0.0,
            dual_bound=math.nan,
            status="heuristic",
            method="lp-rounded",
            compute_gap=False,
        )
    # x_j (m setups) then y_g (g head positions); cover rows sum x >= 1, x_j - y_g(j) <= 0
    g = inst.g
    sub = sp.csr_array(inst.cover[:, items].astype(np.float64))
    cost = np.concatenate([inst.setup_cost, inst.group_cost])
    a_cov = sp.hstack([sub.T, sp.csr_array((items.size, g))], format="csr")
    link = sp.hstack(
        [
            sp.eye_array(m, format="csr"),
            -sp.csr_array((np.ones(m), (np.arange(m), inst.setup_group)), shape=(m, g)),
        ],
        format="csr",
    )
    cons = [
        LinearConstraint(a_cov, lb=np.ones(items.size), ub=np.full(items.size, np.inf)),
        LinearConstraint(link, lb=np.full(m, -np.inf), ub=np.zeros(m)),
    ]
    lp = milp(cost, constraints=cons, bounds=Bounds(0.0, 1.0), integrality=np.zeros(cost.size))
    if lp.status != 0 or lp.x is None:
        raise RuntimeError(f"HiGHS LP relaxation failed: status {lp.status}: {lp.message}")
    x = lp.x[:m]
    a = inst.cover
    uncovered = inst.coverable.copy()
    chosen = []
    for j in np.lexsort((np.arange(m), -x)).tolist():
        if not uncovered.any():
            break
        if np.any(a[j] & uncovered):
            chosen.append(j)
            uncovered &= ~a[j]
    count = a[chosen].sum(axis=0).astype(np.int64)
    sel = set(chosen)
    c = inst.setup_cost
    for j in sorted(chosen, key=lambda k: (-c[k], k)):
        if np.all(count[a[j]] >= 2):  # every item of j is covered by another chosen setup
            sel.discard(j)
            count[a[j]] -= 1
    return _finish(
        inst,
        np.array(sorted(sel), dtype=np.int64),
        lp_bound=float(lp.fun),
        dual_bound=math.nan,
        status="heuristic",
        method="lp-rounded",
        compute_gap=False,
    )
