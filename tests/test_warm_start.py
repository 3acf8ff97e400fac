"""The LP-rounded cover (issue 16): feasible, irredundant, never below the optimum."""

import numpy as np
import pytest

from gearsight.planning.cover_reference import (
    greedy_cover,
    solve_cover_bruteforce,
    solve_cover_cpsat,
)
from gearsight.planning.warm_start import lp_rounded_cover


def instance(seed):
    rng = np.random.default_rng(seed)
    m, n, g = int(rng.integers(2, 12)), int(rng.integers(1, 10)), int(rng.integers(1, 4))
    cover = rng.random((m, n)) < 0.35
    cost = rng.choice([1.0, 1.5, 2.0], m)
    group = rng.integers(0, g, m)
    return cover, cost, group, rng.choice([0.5, 3.0], g)


@pytest.mark.parametrize("seed", range(30))
def test_lp_rounded_cover_is_feasible_irredundant_and_above_the_optimum(seed):
    cover, cost, group, gcost = instance(seed)
    sol = lp_rounded_cover(cover, cost, group, gcost)
    coverable = cover.any(axis=0)
    chosen = cover[sol.setups]
    assert np.all(chosen.any(axis=0) >= coverable)  # every coverable item covered
    for k in range(len(sol.setups)):  # no setup can be dropped
        rest = np.delete(chosen, k, axis=0)
        assert not np.all(rest.any(axis=0) >= coverable) or not coverable.any()
    best = solve_cover_bruteforce(cover, cost, group, gcost)
    assert sol.objective >= best.objective - 1e-9
    assert sol.lp_bound <= best.objective + 1e-7


def test_the_lp_hint_gives_cp_sat_the_better_incumbent_at_a_tiny_limit():
    cover, cost, group, gcost = instance(7)
    g = greedy_cover(cover, cost, group, gcost)
    lp = lp_rounded_cover(cover, cost, group, gcost)
    s = solve_cover_cpsat(cover, cost, group, gcost, work_limit=1e-9, warm_start="lp")
    assert s.objective <= min(g.objective, lp.objective) + 1e-9
