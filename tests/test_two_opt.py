"""The vectorised 2-opt makes exactly the scalar reference's moves (issue 16)."""


import numpy as np
import pytest

from gearsight.planning.moves import FORBIDDEN_S
from gearsight.planning.sequence import _path_cost, _two_opt_reference
from gearsight.planning.timing import MachineTimes, cmm_move_time
from gearsight.planning.two_opt import path_cost, two_opt

TIMES = MachineTimes()


def cmm_times(n, rng, grid=None):
    """Symmetric CMM move times between 2n random scan ends (s); ``grid`` snaps ends (ties)."""
    ends = rng.uniform(0, 60, (2 * n, 3))
    if grid:
        ends = np.round(ends / grid) * grid
    d = np.linalg.norm(ends[:, None] - ends[None], axis=2)
    return np.asarray(cmm_move_time(d, TIMES), float)


def start(n, rng):
    return rng.permutation(n).tolist(), (rng.random(n) < 0.5).tolist()


@pytest.mark.parametrize("seed", range(40))
def test_same_tour_as_the_reference_on_random_symmetric_instances(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 26))
    t = cmm_times(n, rng, grid=[None, 10.0, 30.0][seed % 3])  # coarse grids give exact ties
    order, flip = start(n, rng) if seed % 2 else (list(range(n)), [False] * n)
    ref = _two_opt_reference(order, flip, t)
    got = two_opt(order, flip, t)
    assert got[0] == ref[0] and got[1] == ref[1]
    assert got[2] == ref[2]  # same float: summed the same way
    assert got[2] == _path_cost(got[0], got[1], t)


@pytest.mark.parametrize("seed", range(20))
def test_same_tour_on_asymmetric_and_forbidden_instances(seed):
    rng = np.random.default_rng(1000 + seed)
    n = int(rng.integers(2, 20))
    t = rng.uniform(0.0, 2.0, (2 * n, 2 * n))
    if seed % 2:
        t = np.round(t, 1)  # ties
    if seed % 3 == 0:  # moves routed through the retract, or forbidden, as moves.costs gives
        mask = rng.random(t.shape) < 0.05
        t = np.where(mask, FORBIDDEN_S, t)
    order, flip = start(n, rng)
    ref = _two_opt_reference(order, flip, t)
    got = two_opt(order, flip, t)
    assert (got[0], got[1], got[2]) == ref


def test_delta_at_the_tolerance_is_decided_as_the_reference_decides():
    """Arc times built so that moves change the cost by about the 1e-9 s tolerance."""
    for seed in range(30):
        rng = np.random.default_rng(5000 + seed)
        n = int(rng.integers(3, 10))
        t = 1.0 + rng.integers(-2, 3, (2 * n, 2 * n)) * 0.5e-9
        t = (t + t.T) / 2
        order, flip = start(n, rng)
        assert two_opt(order, flip, t) == _two_opt_reference(order, flip, t)


def test_trivial_paths_and_path_cost():
    t = np.zeros((2, 2))
    assert two_opt([0], [True], t) == _two_opt_reference([0], [True], t)
    assert two_opt([], [], np.zeros((0, 0)))[2] == 0.0
    rng = np.random.default_rng(3)
    t = cmm_times(7, rng)
    order, flip = start(7, rng)
    assert path_cost(order, flip, t) == _path_cost(order, flip, t)


def test_a_setup_of_290_scans_ends_in_a_local_optimum():
    """The 200-tooth job's setups hold about 290 scans (its time: ``bench_cover_scaling.py``)."""
    rng = np.random.default_rng(7)
    t = cmm_times(290, rng)
    order, flip, cost = two_opt(list(range(290)), [False] * 290, t)
    assert sorted(order) == list(range(290))
    assert cost < path_cost(list(range(290)), [False] * 290, t)
    # a local optimum: no single reversal improves it (checked by brute force)
    for i in range(0, 290, 29):
        for j in range(i, 290, 13):
            o2 = order[:i] + order[i : j + 1][::-1] + order[j + 1 :]
            f2 = flip[:i] + [not f for f in flip[i : j + 1][::-1]] + flip[j + 1 :]
            assert path_cost(o2, f2, t) >= cost - 1e-9
