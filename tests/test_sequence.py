"""Sequencing of scans and setups (issue 15): exact when small, never worse, bounds that hold."""

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gearsight.geometry.points import PointSpec, inspection_points
from gearsight.planning.plan import PlanOptions, check_plan, make_plan
from gearsight.planning.plan_model import Setup
from gearsight.planning.schedule import _gotos, setup_transit_time
from gearsight.planning.sequence import (
    _assignment_bound,
    _held_karp,
    _path_cost,
    _two_opt_reference,
)
from gearsight.planning.setup_order import (
    _order_cost,
    _rotary_cost,
    _transit_cost,
    order_setups,
    rotary_bound,
    transit_bound,
)
from gearsight.planning.timing import MachineTimes, cmm_move_time

TIMES = MachineTimes()


def end_times(n, seed):
    rng = np.random.default_rng(seed)
    ends = rng.uniform(0, 60, (2 * n, 3))
    d = np.linalg.norm(ends[:, None] - ends[None], axis=2)
    return np.asarray(cmm_move_time(d, TIMES), float)


def brute_path(t, n):
    best = math.inf
    for order in itertools.permutations(range(n)):
        for flip in itertools.product((False, True), repeat=n):
            best = min(best, _path_cost(list(order), list(flip), t))
    return best


@pytest.mark.parametrize("n,seed", [(2, 1), (3, 2), (4, 3), (5, 4), (5, 5)])
def test_held_karp_is_the_brute_force_optimum(n, seed):
    t = end_times(n, seed)
    order, flip, cost = _held_karp(t, n)
    assert sorted(order) == list(range(n))
    assert cost == pytest.approx(_path_cost(order, flip, t), abs=1e-12)
    assert cost == pytest.approx(brute_path(t, n), abs=1e-9)
    pair = t.reshape(n, 2, n, 2).min(axis=(1, 3))
    assert _assignment_bound(pair) <= cost + 1e-9


@settings(max_examples=30, deadline=None)
@given(st.integers(2, 12), st.integers(0, 10_000))
def test_two_opt_is_never_worse_and_never_below_the_bound(n, seed):
    t = end_times(n, seed)
    base = list(range(n)), [False] * n
    order, flip, cost = _two_opt_reference(*base, t)
    assert sorted(order) == list(range(n))
    assert cost <= _path_cost(*base, t) + 1e-9
    pair = t.reshape(n, 2, n, 2).min(axis=(1, 3))
    assert _assignment_bound(pair) <= cost + 1e-9
    if n <= 6:
        assert _assignment_bound(pair) <= brute_path(t, n) + 1e-9


def fixed(index, omega):
    return Setup(index, omega, "fixed", [], np.zeros(0, np.int64), np.zeros(0))


@settings(max_examples=40, deadline=None)
@given(
    st.lists(st.tuples(st.integers(0, 2), st.floats(0, 2 * math.pi - 1e-3)), min_size=1, max_size=6)
)
def test_setup_order_is_never_worse_and_the_rotary_bound_holds(spec):
    setups = [fixed(i, w) for i, w in spec]
    best = order_setups(setups, TIMES)
    assert sorted(id(s) for s in best) == sorted(id(s) for s in setups)
    assert _order_cost(best, TIMES) <= _order_cost(setups, TIMES) + 1e-9
    grouped = sorted(setups, key=lambda s: s.index)
    assert _order_cost(best, TIMES) <= _order_cost(grouped, TIMES) + 1e-9
    brute = min(_rotary_cost(list(p), TIMES) for p in itertools.permutations(setups))
    assert rotary_bound(setups, TIMES) <= brute + 1e-9


def random_transit(setups, seed):
    """Made-up first and last GOTO points (mm) for each setup."""
    rng = np.random.default_rng(seed)
    return {id(s): (rng.uniform(-80, 80, 3), rng.uniform(-80, 80, 3)) for s in setups}


@settings(max_examples=40, deadline=None)
@given(
    st.lists(
        st.tuples(st.integers(0, 2), st.floats(0, 2 * math.pi - 1e-3)), min_size=1, max_size=6
    ),
    st.integers(0, 2**32 - 1),
)
def test_setup_order_with_the_cmm_moves_between_setups_is_never_worse(spec, seed):
    setups = [fixed(i, w) for i, w in spec]
    tr = random_transit(setups, seed)
    best = order_setups(setups, TIMES, transit=tr)
    assert sorted(id(s) for s in best) == sorted(id(s) for s in setups)
    blind = order_setups(setups, TIMES)  # ordered for head and table time alone
    for other in (setups, blind, sorted(setups, key=lambda s: s.index)):
        assert _order_cost(best, TIMES, tr) <= _order_cost(other, TIMES, tr) + 1e-9


@settings(max_examples=30, deadline=None)
@given(
    st.lists(st.floats(0, 2 * math.pi - 1e-3), min_size=1, max_size=3), st.integers(0, 2**32 - 1)
)
def test_setup_order_of_one_head_group_of_three_is_the_brute_force_optimum(omegas, seed):
    setups = [fixed(0, w) for w in omegas]
    tr = random_transit(setups, seed)
    best = order_setups(setups, TIMES, transit=tr)
    brute = min(_order_cost(list(p), TIMES, tr) for p in itertools.permutations(setups))
    assert _order_cost(best, TIMES, tr) == pytest.approx(brute, abs=1e-9)


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 6), st.integers(0, 2**32 - 1))
def test_the_transit_bound_holds_over_every_order(n, seed):
    setups = [fixed(0, 0.0) for _ in range(n)]
    tr = random_transit(setups, seed)
    brute = min(_transit_cost(list(p), TIMES, tr) for p in itertools.permutations(setups))
    bound = transit_bound(setups, TIMES, tr)
    assert 0.0 <= bound <= brute + 1e-9
    if n >= 2:
        assert bound > 0.0  # distinct made-up points: every move costs something


def test_the_setup_orders_cost_is_the_time_models(table1, probe):
    """What order_setups minimises is time_plan's head, rotary and transit time."""
    from gearsight.io.files import load_head

    pts = inspection_points(table1, PointSpec(teeth=(1, 2, 3), sections=4, points_per_profile=8))
    index = load_head("ph10").positions
    opts = PlanOptions()
    plan = make_plan(table1, pts, index, probe, options=opts)
    tr = {id(s): _gotos(pts, s, index, probe, opts.clearance_mm) for s in plan.setups}
    transit = setup_transit_time(plan.setups, pts, index, probe, TIMES, opts.clearance_mm)
    assert transit > 0
    model = plan.totals["head_index"] + plan.totals["rotary"] + transit
    assert _order_cost(plan.setups, TIMES, tr) == pytest.approx(model, abs=1e-9)


@pytest.mark.parametrize("method", ["optimal", "paper"])
def test_sequencing_shortens_a_plan_and_keeps_it_feasible(table1, probe, method):
    from gearsight.io.files import load_head

    pts = inspection_points(table1, PointSpec(teeth=(1, 2, 3), sections=4, points_per_profile=8))
    index = load_head("ph10").positions
    plans = {
        seq: make_plan(table1, pts, index, probe, options=PlanOptions(method=method, sequence=seq))
        for seq in (False, True)
    }
    before, after = plans[False], plans[True]
    assert after.totals["total"] <= before.totals["total"] + 1e-9
    assert check_plan(table1, pts, index, probe, after) == []
    got = sorted(np.concatenate([s.points for s in after.setups]).tolist())
    assert got == sorted(np.concatenate([s.points for s in before.setups]).tolist())
    for p in plans.values():
        o = p.optimality
        assert o["sequencing_lower_bound_s"] <= p.totals["total"] + 1e-9
        assert 0.0 <= o["sequencing_gap"] < 1.0
        if method == "optimal":
            assert o["total_lower_bound_s"] <= min(q.totals["total"] for q in plans.values())
            assert o["total_lower_bound_s"] <= o["sequencing_lower_bound_s"] + 1e-9
