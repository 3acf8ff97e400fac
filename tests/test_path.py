"""Tests for gearsight.planning.path (Smith & Zheng 2001, section 2, eqs 1-6)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize

from gearsight.errors import InputError
from gearsight.planning.path import (
    box_constrained_path,
    box_kkt_residuals,
    clip_path,
    paper_path,
    path_cost,
    path_cost_gradient,
    piecewise_path,
    piecewise_path_bruteforce,
    random_windows,
    tridiagonal_system,
    unconstrained_path,
)

SETTINGS = settings(max_examples=80, deadline=None, derandomize=True)
FIG3 = (10.0, 1.0)  # (C_omega, C_v) of Fig. 3
FIG4 = (1.0, 10.0)  # (C_omega, C_v) of Fig. 4

seeds = st.integers(min_value=0, max_value=2**32 - 1)
log_weights = st.floats(min_value=-3.0, max_value=3.0, allow_nan=False)


# --------------------------------------------------------------------------- helpers
def dense_from_banded(ab):
    q = ab.shape[1]
    a = np.diag(ab[1])
    if q > 1:
        a += np.diag(ab[0, 1:], 1) + np.diag(ab[2, :-1], -1)
    return a


def hessian(q, cw, cv):
    """Dense Hessian of J, built independently of the module."""
    lap = np.zeros((q, q))
    for k in range(q - 1):
        lap[k, k] += 1
        lap[k + 1, k + 1] += 1
        lap[k, k + 1] -= 1
        lap[k + 1, k] -= 1
    return 2.0 * (cw * lap + cv * np.eye(q))


def fd_gradient(w, v, cw, cv, h=1e-4):
    g = np.empty_like(w)
    for k in range(w.size):
        e = np.zeros_like(w)
        e[k] = h
        g[k] = (path_cost(w + e, v, cw, cv) - path_cost(w - e, v, cw, cv)) / (2 * h)
    return g


def random_box(rng, q):
    """Windows of several kinds: centred on v, offset from v, zero width, unbounded."""
    v = rng.uniform(-1.0, 1.0, q)
    kind = rng.integers(3)
    if kind == 0:
        rho = rng.uniform(0.0, 0.4, q)
        lo, hi = v - rho, v + rho
    elif kind == 1:
        lo = rng.uniform(-1.0, 1.0, q)
        hi = lo + rng.uniform(0.0, 0.5, q) * (rng.random(q) > 0.2)
    else:
        lo = np.where(rng.random(q) < 0.3, -np.inf, rng.uniform(-1.0, 0.5, q))
        hi = np.where(rng.random(q) < 0.3, np.inf, np.maximum(lo, -1.0) + rng.uniform(0, 1, q))
    return v, lo, hi


def check_kkt(res, v, lo, hi, cw, cv, rtol=1e-12):
    """Independent KKT check with the dense Hessian."""
    w = res.omega
    mu_lo, mu_hi = res.multipliers
    g = hessian(v.size, cw, cv) @ w - 2.0 * cv * v
    scale = 2.0 * (4.0 * cw + cv) * max(1.0, np.abs(w).max(), np.abs(v).max())
    assert np.all(w >= lo) and np.all(w <= hi), "infeasible"
    assert np.all(mu_lo >= 0) and np.all(mu_hi >= 0), "negative multiplier"
    assert np.abs(g - mu_lo + mu_hi).max() <= rtol * scale, "stationarity"
    fin_lo, fin_hi = np.isfinite(lo), np.isfinite(hi)
    assert np.all(mu_lo[~fin_lo] == 0) and np.all(mu_hi[~fin_hi] == 0)
    assert np.abs(mu_lo[fin_lo] * (w - lo)[fin_lo]).max(initial=0) <= rtol * scale
    assert np.abs(mu_hi[fin_hi] * (hi - w)[fin_hi]).max(initial=0) <= rtol * scale
    r = box_kkt_residuals(res, v, lo, hi, cw, cv)
    assert max(r.values()) <= rtol


def total_variation(w):
    return float(np.abs(np.diff(w)).sum())


# --------------------------------------------------------------------------- eqs 3-5
@pytest.mark.parametrize("q", [1, 2, 3, 7, 50])
@pytest.mark.parametrize("weights", [FIG3, FIG4, (1.0, 1.0), (1e3, 1e-2)])
def test_banded_matrix_is_corrected_eq4_and_matches_dense_solve(q, weights):
    cw, cv = weights
    rng = np.random.default_rng(q)
    v = rng.uniform(-1, 1, q)
    ab, rhs = tridiagonal_system(v, cw, cv)
    a = dense_from_banded(ab)
    gamma = -2.0 - cv / cw
    expected = np.diag(np.full(q, gamma)) + np.diag(np.ones(q - 1), 1) + np.diag(np.ones(q - 1), -1)
    expected[0, 0] += 1.0
    expected[-1, -1] += 1.0
    np.testing.assert_array_equal(a, expected)
    np.testing.assert_allclose(rhs, -(cv / cw) * v, rtol=0, atol=0)
    w_dense = np.linalg.solve(a, rhs)
    np.testing.assert_allclose(unconstrained_path(v, cw, cv), w_dense, rtol=1e-12, atol=1e-12)


@SETTINGS
@given(seed=seeds, q=st.integers(1, 12), lw=log_weights, lv=log_weights)
def test_dense_system_is_gradient_of_J(seed, q, lw, lv):
    """dJ/dw = -2 C_omega (A w - z) for any w; checked by finite differences of J."""
    cw, cv = 10.0**lw, 10.0**lv
    rng = np.random.default_rng(seed)
    v = rng.uniform(-1, 1, q)
    w = rng.uniform(-1, 1, q)
    ab, z = tridiagonal_system(v, cw, cv)
    a = dense_from_banded(ab)
    g_fd = fd_gradient(w, v, cw, cv)
    g_sys = -2.0 * cw * (a @ w - z)
    scale = 2.0 * (4.0 * cw + cv)
    np.testing.assert_allclose(g_sys, g_fd, rtol=0, atol=1e-8 * scale)
    np.testing.assert_allclose(path_cost_gradient(w, v, cw, cv), g_fd, rtol=0, atol=1e-8 * scale)


def test_printed_rhs_of_eq4_is_wrong():
    """The printed right-hand side -(C_w/C_v) v does not give a stationary point."""
    v, _ = random_windows(15, 3)
    cw, cv = FIG3
    ab, _ = tridiagonal_system(v, cw, cv)
    w_printed = np.linalg.solve(dense_from_banded(ab), -(cw / cv) * v)
    assert np.abs(path_cost_gradient(w_printed, v, cw, cv)).max() > 1e-3
    w = unconstrained_path(v, cw, cv)
    assert np.abs(path_cost_gradient(w, v, cw, cv)).max() < 1e-12 * 2 * (4 * cw + cv)


@SETTINGS
@given(seed=seeds, q=st.integers(1, 200), lw=log_weights, lv=log_weights)
def test_unconstrained_solution_has_zero_gradient(seed, q, lw, lv):
    cw, cv = 10.0**lw, 10.0**lv
    v = np.random.default_rng(seed).uniform(-2, 2, q)
    w = unconstrained_path(v, cw, cv)
    g = path_cost_gradient(w, v, cw, cv)
    assert np.abs(g).max() <= 1e-12 * 2.0 * (4.0 * cw + cv) * max(1.0, np.abs(v).max())
    # and it is the minimum: any perturbation costs more
    d = np.random.default_rng(seed + 1).normal(size=q) * 1e-3
    assert path_cost(w + d, v, cw, cv) > path_cost(w, v, cw, cv)


@pytest.mark.parametrize("seed", range(10))
def test_fig3_weights_smoother_than_fig4_and_fig4_closer_to_centres(seed):
    v, _ = random_windows(20, seed)
    w3 = unconstrained_path(v, *FIG3)
    w4 = unconstrained_path(v, *FIG4)
    assert total_variation(w3) < total_variation(w4)
    assert np.linalg.norm(w4 - v) < np.linalg.norm(w3 - v)
    # C_v/C_w < 1 tends to a constant; C_v/C_w > 1 tends to v (paper, text after Fig. 4)
    assert total_variation(w3) < 0.5 * total_variation(v)
    assert np.linalg.norm(w4 - v) < 0.5 * np.linalg.norm(v - v.mean())


# --------------------------------------------------------------------------- eq 6
@SETTINGS
@given(seed=seeds, q=st.integers(1, 30))
def test_clip_path_is_eq6(seed, q):
    rng = np.random.default_rng(seed)
    v = rng.uniform(-1, 1, q)
    rho = rng.uniform(0, 0.3, q) * (rng.random(q) > 0.2)
    w = rng.uniform(-1.5, 1.5, q)
    w_hat = clip_path(w, v, rho)
    np.testing.assert_allclose(w_hat, np.clip(w, v - rho, v + rho), rtol=0, atol=1e-15)
    inside = np.abs(w - v) <= rho  # corrected condition |w* - v| > rho for clipping
    np.testing.assert_array_equal(w_hat[inside], w[inside])
    assert np.all(np.abs(w_hat - v) <= rho + 1e-15)


def test_paper_path_is_unconstrained_then_clipped():
    v, rho = random_windows(25, 11)
    res = paper_path(v, rho, *FIG3)
    np.testing.assert_array_equal(res.omega_star, unconstrained_path(v, *FIG3))
    np.testing.assert_array_equal(res.omega, clip_path(res.omega_star, v, rho))
    assert res.cost == pytest.approx(path_cost(res.omega, v, *FIG3), rel=1e-15)


# --------------------------------------------------------------------------- box QP
@SETTINGS
@given(seed=seeds, q=st.integers(1, 40), lw=log_weights, lv=log_weights)
def test_box_qp_satisfies_kkt(seed, q, lw, lv):
    cw, cv = 10.0**lw, 10.0**lv
    v, lo, hi = random_box(np.random.default_rng(seed), q)
    res = box_constrained_path(v, lo, hi, cw, cv)
    check_kkt(res, v, lo, hi, cw, cv)
    assert res.cost == pytest.approx(path_cost(res.omega, v, cw, cv), rel=1e-14, abs=1e-300)


@SETTINGS
@given(seed=seeds, q=st.integers(1, 40), lw=log_weights, lv=log_weights)
def test_box_qp_never_worse_than_clipping(seed, q, lw, lv):
    cw, cv = 10.0**lw, 10.0**lv
    rng = np.random.default_rng(seed)
    v = rng.uniform(-1, 1, q)
    rho = rng.uniform(0, 0.4, q)
    exact = box_constrained_path(v, v - rho, v + rho, cw, cv)
    clipped = paper_path(v, rho, cw, cv)
    assert exact.cost <= clipped.cost * (1 + 1e-12) + 1e-15 * (cw + cv)


@settings(max_examples=40, deadline=None, derandomize=True)
@given(seed=seeds, q=st.integers(1, 8), lw=st.floats(-1.5, 1.5), lv=st.floats(-1.5, 1.5))
def test_box_qp_matches_lbfgsb(seed, q, lw, lv):
    cw, cv = 10.0**lw, 10.0**lv
    rng = np.random.default_rng(seed)
    v = rng.uniform(-1, 1, q)
    lo = rng.uniform(-1, 1, q)
    hi = lo + rng.uniform(0.05, 0.5, q)
    res = box_constrained_path(v, lo, hi, cw, cv)
    ref = minimize(
        lambda w: path_cost(w, v, cw, cv),
        np.clip(v, lo, hi),
        jac=lambda w: path_cost_gradient(w, v, cw, cv),
        method="L-BFGS-B",
        bounds=list(zip(lo, hi, strict=True)),
        options={"ftol": 1e-15, "gtol": 1e-13, "maxiter": 100_000, "maxcor": 30},
    )
    scale = max(1.0, abs(ref.fun))
    assert res.cost <= ref.fun + 1e-13 * scale  # exact is never beaten
    assert ref.fun - res.cost <= 1e-8 * scale  # and L-BFGS-B gets there too
    np.testing.assert_allclose(res.omega, ref.x, atol=1e-4)


def brute_force_box(v, lo, hi, cw, cv):
    """Enumerate all 3^q active sets, solve each equality QP densely, keep feasible."""
    q = v.size
    h = hessian(q, cw, cv)
    b = 2.0 * cv * v
    best = np.inf
    for status in itertools.product((0, 1, 2), repeat=q):
        status = np.array(status)
        fixed = status > 0
        w = np.where(status == 1, lo, hi).astype(float)
        free = ~fixed
        if free.any():
            rhs = b[free] - h[np.ix_(free, fixed)] @ w[fixed]
            w[free] = np.linalg.solve(h[np.ix_(free, free)], rhs)
        if np.all(w >= lo - 1e-12) and np.all(w <= hi + 1e-12):
            best = min(best, path_cost(np.clip(w, lo, hi), v, cw, cv))
    return best


@settings(max_examples=40, deadline=None, derandomize=True)
@given(seed=seeds, q=st.integers(1, 6), lw=log_weights, lv=log_weights)
def test_box_qp_matches_active_set_enumeration(seed, q, lw, lv):
    cw, cv = 10.0**lw, 10.0**lv
    rng = np.random.default_rng(seed)
    v = rng.uniform(-1, 1, q)
    lo = rng.uniform(-1, 1, q)
    hi = lo + rng.uniform(0.0, 0.5, q)
    res = box_constrained_path(v, lo, hi, cw, cv)
    ref = brute_force_box(v, lo, hi, cw, cv)
    assert res.cost == pytest.approx(ref, rel=1e-10, abs=1e-14)


@SETTINGS
@given(seed=seeds, q=st.integers(1, 40), lw=log_weights, lv=log_weights)
def test_primal_active_set_safeguard_agrees(seed, q, lw, lv):
    """Force the cycling safeguard (no PDAS iterations): same optimum, exact KKT."""
    cw, cv = 10.0**lw, 10.0**lv
    v, lo, hi = random_box(np.random.default_rng(seed), q)
    ref = box_constrained_path(v, lo, hi, cw, cv)
    res = box_constrained_path(v, lo, hi, cw, cv, max_pdas_iterations=0)
    assert res.method == "pdas+primal"
    check_kkt(res, v, lo, hi, cw, cv)
    np.testing.assert_allclose(res.omega, ref.omega, rtol=0, atol=1e-10)


@pytest.mark.parametrize("weights", [FIG3, FIG4, (1e4, 1.0)])
def test_box_qp_large_q_is_fast_and_exact(weights):
    q = 100_000
    v, rho = random_windows(q, 42)
    res = box_constrained_path(v, v - rho, v + rho, *weights)
    assert res.method == "pdas"
    assert res.iterations <= 20  # its speed is benchmarked, not timed here
    r = box_kkt_residuals(res, v, v - rho, v + rho, *weights)
    assert max(r.values()) <= 1e-12
    assert res.cost <= paper_path(v, rho, *weights).cost


# --------------------------------------------------------------------------- DP
def random_pieces(rng, q, max_pieces=3):
    pieces = []
    for _ in range(q):
        m = int(rng.integers(1, max_pieces + 1))
        p = np.sort(rng.uniform(-1, 1, 2 * m)).reshape(m, 2)
        zero = rng.random(m) < 0.15
        p[zero, 1] = p[zero, 0]
        pieces.append(p[rng.permutation(m)])  # the caller's order need not be sorted
    return pieces


def assert_feasible(res, pieces):
    for k, (x, p) in enumerate(zip(res.omega, pieces, strict=True)):
        lo, hi = p[res.choice[k]]
        assert lo <= x <= hi


@settings(max_examples=60, deadline=None, derandomize=True)
@given(seed=seeds, q=st.integers(1, 6), lw=log_weights, lv=log_weights)
def test_dp_equals_bruteforce(seed, q, lw, lv):
    cw, cv = 10.0**lw, 10.0**lv
    rng = np.random.default_rng(seed)
    pieces = random_pieces(rng, q)
    v = rng.uniform(-1, 1, q)
    dp = piecewise_path(pieces, v, cw, cv)
    bf = piecewise_path_bruteforce(pieces, v, cw, cv)
    assert_feasible(dp, pieces)
    assert_feasible(bf, pieces)
    tol_abs = 1e-13 * (cw + cv)
    assert dp.cost == pytest.approx(bf.cost, rel=1e-9, abs=tol_abs)
    assert dp.value == pytest.approx(dp.cost, rel=1e-9, abs=tol_abs)
    assert dp.cost == pytest.approx(path_cost(dp.omega, v, cw, cv), rel=1e-14, abs=1e-300)


def test_dp_global_optimum_beats_local_choice():
    """A case where the nearest piece at each point is not globally optimal."""
    pieces = [np.array([[0.0, 0.1]]), np.array([[-1.0, -0.9], [0.95, 1.0]]), np.array([[0.0, 0.1]])]
    v = np.array([0.0, 0.0, 0.0])
    for cw, cv in [FIG3, FIG4, (1.0, 1.0)]:
        dp = piecewise_path(pieces, v, cw, cv)
        bf = piecewise_path_bruteforce(pieces, v, cw, cv)
        assert dp.cost == pytest.approx(bf.cost, rel=1e-12)
    # asymmetric: pulling towards v_2 = 0.5 makes the upper piece better
    v = np.array([0.0, 0.5, 0.0])
    dp = piecewise_path(pieces, v, *FIG4)
    assert dp.choice[1] == 1
    assert dp.cost == pytest.approx(piecewise_path_bruteforce(pieces, v, *FIG4).cost, rel=1e-12)


@SETTINGS
@given(seed=seeds, q=st.integers(1, 30), lw=log_weights, lv=log_weights)
def test_dp_with_single_pieces_equals_box_qp(seed, q, lw, lv):
    cw, cv = 10.0**lw, 10.0**lv
    rng = np.random.default_rng(seed)
    v = rng.uniform(-1, 1, q)
    lo = rng.uniform(-1, 1, q)
    hi = lo + rng.uniform(0, 0.5, q)
    dp = piecewise_path([np.array([[a, b]]) for a, b in zip(lo, hi, strict=True)], v, cw, cv)
    box = box_constrained_path(v, lo, hi, cw, cv)
    assert dp.cost == pytest.approx(box.cost, rel=1e-12, abs=1e-14)


def test_dp_moderate_size_runs():
    rng = np.random.default_rng(5)
    q = 200
    pieces = random_pieces(rng, q)
    v = rng.uniform(-1, 1, q)
    dp = piecewise_path(pieces, v, *FIG3)
    assert_feasible(dp, pieces)
    assert dp.value == pytest.approx(dp.cost, rel=1e-10)
    # no single-coordinate move to another piece can improve a global optimum
    for k in range(q):
        for lo, hi in pieces[k]:
            w = dp.omega.copy()
            for x in np.linspace(lo, hi, 5):
                w[k] = x
                assert path_cost(w, v, *FIG3) >= dp.cost - 1e-12 * dp.cost


def test_dp_rejects_overlapping_or_bad_pieces():
    v = np.zeros(2)
    with pytest.raises(InputError):
        piecewise_path([np.array([[0.0, 1.0], [0.5, 2.0]]), np.array([[0.0, 1.0]])], v, 1, 1)
    with pytest.raises(InputError):
        piecewise_path([np.array([[1.0, 0.0]]), np.array([[0.0, 1.0]])], v, 1, 1)
    with pytest.raises(InputError):
        piecewise_path([np.array([[0.0, 1.0]])], v, 1, 1)
    with pytest.raises(InputError):
        piecewise_path([np.array([[0.0, np.inf]]), np.array([[0.0, 1.0]])], v, 1, 1)


# --------------------------------------------------------------------------- edge cases
def test_single_point():
    v = np.array([0.3])
    assert unconstrained_path(v, *FIG3) == pytest.approx([0.3])
    ab, rhs = tridiagonal_system(v, *FIG3)
    assert dense_from_banded(ab)[0, 0] == pytest.approx(-FIG3[1] / FIG3[0])
    res = box_constrained_path(v, 0.5, 0.7, *FIG3)
    assert res.omega[0] == 0.5
    assert res.multipliers[0, 0] == pytest.approx(2 * FIG3[1] * 0.2)
    assert res.cost == pytest.approx(FIG3[1] * 0.04)
    assert paper_path(v, 0.1, *FIG3).omega[0] == pytest.approx(0.3)
    dp = piecewise_path([np.array([[-1.0, -0.5], [0.4, 0.6]])], v, *FIG3)
    assert dp.omega[0] == pytest.approx(0.4) and dp.choice[0] == 1


def test_all_windows_equal():
    q = 12
    v = np.full(q, 0.25)
    w = unconstrained_path(v, *FIG3)
    np.testing.assert_allclose(w, v, atol=1e-14)
    res = box_constrained_path(v, v - 0.1, v + 0.1, *FIG3)
    np.testing.assert_allclose(res.omega, v, atol=1e-14)
    assert res.cost == pytest.approx(0.0, abs=1e-25)
    assert paper_path(v, 0.1, *FIG3).cost == pytest.approx(0.0, abs=1e-25)
    # identical windows away from the centres: the path sits on the common edge
    res = box_constrained_path(v, 0.5, 0.6, *FIG4)
    np.testing.assert_array_equal(res.omega, np.full(q, 0.5))
    np.testing.assert_allclose(res.multipliers[0], 2 * FIG4[1] * 0.25, rtol=1e-12)


def test_zero_width_windows():
    rng = np.random.default_rng(8)
    q = 20
    v = rng.uniform(-1, 1, q)
    rho = np.where(rng.random(q) < 0.5, 0.0, 0.2)
    for cw, cv in (FIG3, FIG4):
        res = box_constrained_path(v, v - rho, v + rho, cw, cv)
        check_kkt(res, v, v - rho, v + rho, cw, cv)
        np.testing.assert_array_equal(res.omega[rho == 0], v[rho == 0])
        all_zero = box_constrained_path(v, v, v, cw, cv)
        np.testing.assert_array_equal(all_zero.omega, v)
        assert all_zero.cost == pytest.approx(cw * np.sum(np.diff(v) ** 2), rel=1e-14)
        assert paper_path(v, 0.0, cw, cv).cost == pytest.approx(all_zero.cost, rel=1e-14)
    pieces = [np.array([[x, x]]) for x in v]
    assert piecewise_path(pieces, v, *FIG3).cost == pytest.approx(FIG3[0] * np.sum(np.diff(v) ** 2))


@pytest.mark.parametrize("ratio", [1e-8, 1e-4, 1e4, 1e8])
def test_extreme_weight_ratios(ratio):
    """ratio = C_v / C_w: tiny -> nearly constant path; huge -> path ~ v."""
    v, rho = random_windows(30, 9)
    cw, cv = 1.0, ratio
    w = unconstrained_path(v, cw, cv)
    g = path_cost_gradient(w, v, cw, cv)
    assert np.abs(g).max() <= 1e-9 * 2 * (4 * cw + cv)
    if ratio < 1:
        assert np.ptp(w) < 1e-2 * np.ptp(v) + 1e-12
        assert w.mean() == pytest.approx(v.mean(), abs=1e-6)
    else:
        np.testing.assert_allclose(w, v, atol=10 / ratio)
    res = box_constrained_path(v, v - rho, v + rho, cw, cv)
    check_kkt(res, v, v - rho, v + rho, cw, cv, rtol=1e-11)
    assert res.cost <= paper_path(v, rho, cw, cv).cost * (1 + 1e-12)


def test_zero_smoothing_weight_is_infinite_ratio():
    v, rho = random_windows(10, 4)
    np.testing.assert_array_equal(unconstrained_path(v, 0.0, 1.0), v)
    res = box_constrained_path(v, v + 0.01, v + 0.2, 0.0, 1.0)
    np.testing.assert_allclose(res.omega, v + 0.01, rtol=0, atol=1e-15)
    pieces = random_pieces(np.random.default_rng(4), 5)
    dp = piecewise_path(pieces, v[:5], 0.0, 1.0)
    bf = piecewise_path_bruteforce(pieces, v[:5], 0.0, 1.0)
    assert dp.cost == pytest.approx(bf.cost, rel=1e-12, abs=1e-15)
    with pytest.raises(InputError):
        tridiagonal_system(v, 0.0, 1.0)


def test_invalid_inputs():
    with pytest.raises(InputError):
        unconstrained_path([], 1, 1)
    with pytest.raises(InputError):
        unconstrained_path([0.0, np.nan], 1, 1)
    with pytest.raises(InputError):
        unconstrained_path([0.0], 1, 0)
    with pytest.raises(InputError):
        unconstrained_path([0.0], -1, 1)
    with pytest.raises(InputError):
        box_constrained_path([0.0, 1.0], [1.0, 0.0], [0.0, 1.0], 1, 1)
    with pytest.raises(InputError):
        clip_path([0.0], [0.0], -1.0)
    with pytest.raises(InputError):
        random_windows(0)


# --------------------------------------------------------------------------- example data
def test_random_windows_distribution_and_seeding():
    v, rho = random_windows(1000, 123)
    assert v.shape == rho.shape == (1000,)
    assert np.all((v >= -0.5) & (v <= 0.5))
    assert np.all((rho >= 0.05) & (rho <= 0.25))
    v2, rho2 = random_windows(1000, np.random.default_rng(123))
    np.testing.assert_array_equal(v, v2)
    np.testing.assert_array_equal(rho, rho2)


@pytest.mark.parametrize(("name", "weights"), [("Fig. 3", FIG3), ("Fig. 4", FIG4)])
def test_report_clipped_over_exact_cost_ratio(name, weights):
    v, rho = random_windows(20, 2001)
    clipped = paper_path(v, rho, *weights)
    exact = box_constrained_path(v, v - rho, v + rho, *weights)
    ratio = clipped.cost / exact.cost
    print(
        f"{name} weights C_w={weights[0]:g}, C_v={weights[1]:g}: "
        f"J_clipped = {clipped.cost:.6g}, J_exact = {exact.cost:.6g}, ratio = {ratio:.6f}"
    )
    assert ratio >= 1.0
    # statistics over many examples
    ratios = []
    for seed in range(200):
        v, rho = random_windows(20, seed)
        c = paper_path(v, rho, *weights).cost
        e = box_constrained_path(v, v - rho, v + rho, *weights).cost
        ratios.append(c / e)
    ratios = np.array(ratios)
    print(
        f"{name}: over 200 examples ratio min {ratios.min():.4f}, "
        f"median {np.median(ratios):.4f}, max {ratios.max():.4f}"
    )
    assert np.all(ratios >= 1.0 - 1e-12)


# --------------------------------------------------------------------------- plotting
def test_path_module_does_not_import_matplotlib():
    import ast
    import inspect

    import gearsight.planning.path

    tree = ast.parse(inspect.getsource(gearsight.planning.path))
    names = [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
    names += [n.module or "" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)]
    assert not any(name.split(".")[0] == "matplotlib" for name in names)


def test_plot_path_example_draws_all_elements():
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    from gearsight.outputs.plots.path import plot_path_example

    v, rho = random_windows(15, 1)
    ax = Figure().add_subplot()
    out = plot_path_example(v, rho, *FIG3, ax=ax)
    assert out is ax
    assert "10" in ax.get_title() and "1" in ax.get_title()
    markers = [line.get_marker() for line in ax.get_lines()]
    assert {"_", "*", "x"} <= set(markers)
    styles = [line.get_linestyle() for line in ax.get_lines()]
    assert "-" in styles
    assert len(ax.collections) == 1  # the window lines
    segs = ax.collections[0].get_segments()
    assert len(segs) == 15
    exact_line = ax.get_lines()[-1]
    exact = box_constrained_path(v, v - rho, v + rho, *FIG3)
    np.testing.assert_allclose(exact_line.get_ydata(), exact.omega)
    import matplotlib.pyplot as plt

    ax2 = plot_path_example(v, rho, *FIG4)
    assert "C_v" in ax2.get_title()
    plt.close(ax2.figure)
