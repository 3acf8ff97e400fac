"""Refinement of superset arcs into exact windows: sampling, bisection, polishing.

The predicate is :class:`gearsight.sight.visibility.PosePredicate` (line of
sight on the mesh, the analytic oracle, body clearance with its bounds); this
module decides where to evaluate it. Inside every superset arc the predicate is
sampled at a step of at most ``step``, every change between two samples is
bisected to ``tol`` and each line-of-sight boundary is then polished on the
analytic oracle (``docs/exact-3d.md``, sections 3 and 5). Two methods give the
same samples and brackets: ``"reference"``, the refinement before issue 16,
and ``"certified"``, which skips work that the clearance certificates prove
needless (:func:`refine_rows`).
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gearsight.sight.thick_sight import pose_tubes_clear, refine_values
from gearsight.sight.windows import TWO_PI, IntervalSet

#: A :class:`gearsight.sight.visibility.PosePredicate` (not imported: that module uses this one).
PosePredicate = Any
#: Default sampling step of the refinement (rad): 1 deg (docs/exact-3d.md).
DEFAULT_STEP = math.radians(1.0)
#: Default bisection tolerance of a boundary (rad).
DEFAULT_TOL = 1e-6


def _halvings(width: float, tol: float) -> int:
    """How often :func:`_bisect` halves brackets at most ``width`` wide to reach ``tol``."""
    n = 0
    while width > tol:
        width *= 0.5
        n += 1
    return n


def _covered(omega: NDArray, ch: NDArray, radius: NDArray, left, right) -> NDArray[np.bool_]:
    """Whether certificate balls cover the brackets ``[omega[ch], omega[ch + 1]]``.

    ``left`` and ``right`` are index arrays of sample centres at or before the
    bracket's start and at or after its end; the ball of centre i is
    ``|w - omega[i]| <= radius[i]`` (none when ``radius[i] < 0``). A ball that
    meets the bracket holds one of its ends, so the union covers it exactly when
    the balls holding the start reach past those holding the end, or either
    side reaches across.
    """
    a, b = omega[ch], omega[ch + 1]
    reach_l = np.full(ch.size, -np.inf)
    for i in left:
        r = radius[i]
        ok = (r >= 0) & (omega[i] + r >= a)
        reach_l = np.where(ok, np.maximum(reach_l, omega[i] + r), reach_l)
    reach_r = np.full(ch.size, np.inf)
    for i in right:
        r = radius[i]
        ok = (r >= 0) & (omega[i] - r <= b)
        reach_r = np.where(ok, np.minimum(reach_r, omega[i] - r), reach_r)
    return (reach_l >= b) | (reach_r <= a) | (reach_l >= reach_r)


def _bisect(pred, pc, ic, lo, hi, v_lo, tol, iterations=None):
    """Bisect predicate changes on [lo, hi] (v_lo = value at lo); returns (lo, hi).

    Halves every bracket until the widest is within ``tol``, or exactly
    ``iterations`` times (so that brackets bisected in groups end as they
    would together).
    """
    lo = lo.copy()
    hi = hi.copy()
    done = 0
    while lo.size and (np.max(hi - lo) > tol if iterations is None else done < iterations):
        done += 1
        mid = 0.5 * (lo + hi)
        v = pred(pc, ic, mid % TWO_PI)
        same = v == v_lo
        lo = np.where(same, mid, lo)
        hi = np.where(same, hi, mid)
    return lo, hi


def _partial_predicate(pred: PosePredicate, clearance: bool, tubes: bool):
    """The predicate with the parts that a certificate proves true left out.

    ``pred(pc, ic, omega)`` (both rays, the clearance, the tubes) where the
    clearance bounds prove the clearance on a bracket (``clearance=False``) or
    an inflated tube proof proves the tubes on it (``tubes=False``): the rays
    first, then each remaining part where the rest holds, as
    :meth:`~gearsight.sight.visibility.PosePredicate.__call__` does.
    """
    if not clearance and not tubes:
        return pred.line_of_sight

    def f(pc: NDArray, ic: NDArray, omega: NDArray) -> NDArray[np.bool_]:
        pred.evaluations += omega.size
        ok = pred.line_of_sight(pc, ic, omega)
        if clearance:
            idx = np.nonzero(ok)[0]
            if idx.size:
                ok[idx] = pred.clearance(pc[idx], ic[idx], omega[idx])
        if tubes and pred.thick is not None and pred.thick.active:
            idx = np.nonzero(ok)[0]
            ok[idx] = pose_tubes_clear(pred, pc[idx], ic[idx], omega[idx])
        return ok

    return f


def polish_boundaries(
    pred: PosePredicate,
    pc: NDArray,
    ic: NDArray,
    lo: NDArray,
    hi: NDArray,
    tol: float,
    stats: dict | None = None,
    window: float = math.radians(0.05),
) -> tuple[NDArray, NDArray]:
    """Move line-of-sight boundaries found on the mesh onto the analytic oracle.

    A boundary bracketed by ``[lo, hi]`` (mesh predicate) where a ray changes
    is searched again with
    :meth:`gearsight.sight.scene.Scene.blocked_analytic` for that ray on
    ``[lo - window, hi + window]`` and bisected to ``tol``. The mesh lies
    within the chordal tolerance of the surfaces, so the mesh boundary lies
    within about ``tolerance / lever`` of the true one, lever being the
    horizontal distance from the measured point at which the ray passes the
    obstacle; where the analytic verdicts at the ends of the widened bracket
    agree (the shift exceeds ``window``, or two changes meet) the mesh
    boundary is kept and counted as unpolished.

    Returns
    -------
    lo, hi : ndarray
        The new brackets (the predicate's value at ``lo`` is unchanged).
    """
    stats = {} if stats is None else stats
    lo = lo.copy()
    hi = hi.copy()
    b_lo, b_hi = pred.ray_clear("beam", pc, ic, lo), pred.ray_clear("beam", pc, ic, hi)
    l_lo, l_hi = pred.ray_clear("lens", pc, ic, lo), pred.ray_clear("lens", pc, ic, hi)
    beam_ch = b_lo != b_hi
    lens_ch = (l_lo != l_hi) & ~beam_ch & b_lo
    # a boundary where no ray changes is a clearance boundary; the clearance is
    # taken as constant across a line-of-sight boundary (1e-6 rad wide)
    same_clear = np.ones(lo.size, dtype=bool)
    polished = np.zeros(lo.size, dtype=bool)
    shift = np.zeros(lo.size)
    for ray, sel in (("beam", beam_ch & same_clear), ("lens", lens_ch & same_clear)):
        idx = np.nonzero(sel)[0]
        if idx.size == 0:
            continue
        a = lo[idx] - window
        b = hi[idx] + window
        va = pred.ray_clear(ray, pc[idx], ic[idx], a, analytic=True)
        vb = pred.ray_clear(ray, pc[idx], ic[idx], b, analytic=True)
        ok = va != vb
        idx, a, b, va = idx[ok], a[ok], b[ok], va[ok]
        while idx.size and np.max(b - a) > tol:
            m = 0.5 * (a + b)
            vm = pred.ray_clear(ray, pc[idx], ic[idx], m, analytic=True)
            same = vm == va
            a = np.where(same, m, a)
            b = np.where(same, b, m)
        shift[idx] = 0.5 * (a + b) - 0.5 * (lo[idx] + hi[idx])
        lo[idx], hi[idx] = a, b
        polished[idx] = True
    los = beam_ch | lens_ch
    stats["los_boundaries"] = int(np.sum(los))
    stats["polished"] = int(np.sum(polished))
    stats["unpolished_los"] = int(np.sum(los & ~polished))
    stats["polish_shift_rad"] = shift[polished]
    return lo, hi


def refine_rows(
    pred: PosePredicate,
    base: IntervalSet,
    n_point_classes: int,
    step: float = DEFAULT_STEP,
    tol: float = DEFAULT_TOL,
    chunk: int = 400_000,
    stats: dict | None = None,
    clearance_spacing: float = math.radians(4.0),
    polish: bool = True,
    method: str = "certified",
) -> IntervalSet:
    """Refine superset rows (point class, index class) by sampling and bisection.

    Parameters
    ----------
    pred : PosePredicate
    base : IntervalSet
        Superset rows, row ``ic * n_point_classes + pc``.
    n_point_classes : int
    step, tol : float
        Largest sampling step and bisection tolerance (rad).
    chunk : int
        Predicate evaluations per batch.
    stats : dict, optional
        Filled with counts and the wall time (s) of each phase: ``los_s``
        (rays at the samples whose clearance is not certainly broken, with the
        Embree scene's build), ``clearance_s``,
        ``bisect_s`` and ``polish_s``.
    clearance_spacing : float
        Clearance bounds are evaluated on a sub-grid of the samples about
        this far apart (rad); a sample within ``(lower - clearance) / lever`` of such a
        sample keeps the clearance and one within
        ``(clearance - upper) / lever`` breaks it
        (:meth:`PosePredicate.clearance_margin`); the others are checked one
        by one.
    polish : bool
        Move line-of-sight boundaries onto the analytic oracle
        (:func:`polish_boundaries`).
    method : {"certified", "reference"}
        ``"reference"``: clearance bounds at every sub-grid sample, rays at
        every sample whose clearance is not certainly broken, and every change
        bisected on the full predicate. ``"certified"`` (the default) computes
        the same predicate values with less work: rays first at every sample,
        clearance bounds only at the sub-grid samples next to a sample with
        both rays clear (elsewhere the predicate is false whatever the
        clearance), and a change whose whole bracket the clearance bounds
        certify clear is bisected on the rays alone (the full predicate
        equals the line of sight there). With the beam's and the receiver's
        tubes on (``pred.thick``), which can change inside such a bracket,
        the tubes are bisected too, except in a bracket whose clearance the
        bounds do not certify and whose tubes one proof at its middle,
        inflated by half its width (:func:`pose_tubes_clear`), holds: there
        the rays and the clearance are bisected without the tubes
        (``stats["bisected_tubes_certified"]``). Both give the same samples, the same
        brackets and the same boundaries; ``docs/exact-3d.md`` (section 8)
        measures the two.

    Returns
    -------
    IntervalSet
        Same rows, exact arcs (interval convention of :mod:`gearsight.sight.windows`).
    """
    if method not in ("certified", "reference"):
        raise ValueError(f"unknown refinement method {method!r}")
    stats = {} if stats is None else stats
    s0, e0 = base.start, base.end
    row_of = np.repeat(np.arange(base.n_rows), base.counts)
    full = (e0 - s0) >= TWO_PI - 1e-12
    k = np.maximum(1, np.ceil((e0 - s0) / step).astype(np.int64))
    n_s = k + 1  # samples per arc, both ends included
    first = np.concatenate([[0], np.cumsum(n_s)])
    arc_of = np.repeat(np.arange(s0.size), n_s)
    j = np.arange(arc_of.size) - first[arc_of]
    omega = s0[arc_of] + (e0 - s0)[arc_of] * (j / k[arc_of])
    pc = row_of[arc_of] % n_point_classes
    ic = row_of[arc_of] // n_point_classes
    # the mesh sectors that the rays need, from every 8th sample (later queries add any missed)
    sub = slice(None, None, 8)
    t0 = time.perf_counter()
    if pred.sectors is None:
        pred.reserve(pc[sub], ic[sub], omega[sub] % TWO_PI)
    # clearance: bounds on a coarse sub-grid certify their neighbours (Lipschitz in omega)
    last = first[1:] - 1
    stride = max(1, int(round(clearance_spacing / step)))
    coarse = (j % stride == 0) | (np.arange(omega.size) == last[arc_of])
    c_req = pred.scene.spec.check.clearance
    r_ok = np.full(omega.size, -1.0)
    r_bad = np.full(omega.size, -1.0)
    done = np.zeros(omega.size, dtype=bool)

    def margins(ci: NDArray) -> None:
        """Clearance certificate radii (rad) at the sub-grid samples ``ci``."""
        ci = ci[~done[ci]]
        for c in range(0, ci.size, chunk):
            sl = ci[c : c + chunk]
            lower, upper, lever = pred.clearance_margin(pc[sl], ic[sl], omega[sl] % TWO_PI)
            r_ok[sl] = np.where(lower >= c_req, (lower - c_req) / lever, -1.0)
            r_bad[sl] = np.where(upper < c_req, (c_req - upper) / lever, -1.0)
        done[ci] = True

    j0 = np.arange(omega.size) - j % stride
    j1 = np.minimum(j0 + stride, last[arc_of])
    d0 = np.abs(omega - omega[j0])
    d1 = np.abs(omega - omega[j1])
    val = np.zeros(omega.size, dtype=bool)
    if method == "reference":
        margins(np.nonzero(coarse)[0])
        bad = (d0 < r_bad[j0]) | (d1 < r_bad[j1])
        t1 = time.perf_counter()
        # rays only where the clearance is not certainly broken
        ray_i = np.nonzero(~bad)[0]
        for c in range(0, ray_i.size, chunk):
            sl = ray_i[c : c + chunk]
            val[sl] = pred.line_of_sight(pc[sl], ic[sl], omega[sl] % TWO_PI)
        t2 = time.perf_counter()
    else:
        # rays first at every sample; clearance bounds only next to clear rays
        t1 = time.perf_counter()
        for c in range(0, omega.size, chunk):
            sl = slice(c, c + chunk)
            val[sl] = pred.line_of_sight(pc[sl], ic[sl], omega[sl] % TWO_PI)
        t2 = time.perf_counter()
        margins(np.unique(np.concatenate([j0[val], j1[val]])))
        bad = (d0 < r_bad[j0]) | (d1 < r_bad[j1])
        val &= ~bad
    good = (d0 <= r_ok[j0]) | (d1 <= r_ok[j1])
    if method != "reference" and stride > 1:
        # a cell with samples still undecided gets bounds at the sample nearest its
        # middle too, which certify its neighbours in the same way
        jm = np.minimum(j0 + stride // 2, j1)
        und = val & ~good
        margins(np.unique(jm[und]))
        dm = np.abs(omega - omega[jm])
        good |= und & (dm <= r_ok[jm])
        mid_bad = und & (dm < r_bad[jm])
        val &= ~mid_bad
        bad |= mid_bad
    todo = np.nonzero(val & ~good)[0]
    for c in range(0, todo.size, chunk):
        sl = todo[c : c + chunk]
        val[sl] = pred.clearance(pc[sl], ic[sl], omega[sl] % TWO_PI)
    t3 = time.perf_counter()
    tubes = pred.thick is not None and pred.thick.active
    if tubes:  # the beam's and the receiver's tubes where the rest holds
        val, tube_stats = refine_values(pred, pc, ic, omega, val, j, last, arc_of)
        stats.update(tube_stats)
    stats["tubes_s"] = time.perf_counter() - t3
    t3 = time.perf_counter()
    stats["clearance_certified"] = int(np.sum((good | bad)[done[j0] | done[j1]]))
    stats["clearance_certified_broken"] = int(np.sum(bad))
    stats["clearance_checked"] = int(todo.size)
    stats["clearance_bound_samples"] = int(np.sum(done))
    pred.evaluations += omega.size
    stats["samples"] = int(omega.size)
    # changes between consecutive samples of an arc
    nxt_ok = np.ones(omega.size, dtype=bool)
    nxt_ok[last] = False
    ch = np.nonzero(nxt_ok & (val != np.roll(val, -1)))[0]
    stats["boundaries"] = int(ch.size)
    if method == "reference":
        lo, hi = _bisect(pred, pc[ch], ic[ch], omega[ch], omega[ch + 1], val[ch], tol)
    else:
        # a bracket that the clearance bounds of its sub-grid cell, or of its own
        # ends, cover keeps the clearance throughout: bisect the rays alone there
        margins(np.unique(np.concatenate([j0[ch], j1[ch]])))
        clear = _covered(omega, ch, r_ok, (j0[ch], ch), (j1[ch], ch + 1))
        margins(np.unique(np.concatenate([ch[~clear], ch[~clear] + 1])))
        clear = _covered(omega, ch, r_ok, (j0[ch], ch), (j1[ch], ch + 1))
        # the tubes change within a bracket too; a bracket whose tubes one inflated proof
        # covers (at its middle, for half its width either side) keeps them throughout
        # (tried only where the clearance may change: elsewhere the tubes must, and a
        # failing proof costs more than it saves)
        tube_ok = np.zeros(ch.size, dtype=bool)
        try_ = np.nonzero(~clear)[0] if tubes else np.zeros(0, dtype=np.int64)
        if try_.size:
            c_ = ch[try_]
            width = omega[c_ + 1] - omega[c_]
            tube_ok[try_] = pose_tubes_clear(
                pred, pc[c_], ic[c_], (omega[c_] + 0.5 * width) % TWO_PI, 0.5 * float(np.max(width))
            )
        lo = np.empty(ch.size)
        hi = np.empty(ch.size)
        n_it = _halvings(float(np.max(omega[ch + 1] - omega[ch], initial=0.0)), tol)
        for c_ok in (True, False):
            for t_ok in (True, False):
                sel = (clear == c_ok) & ((tube_ok | (not tubes)) == t_ok)
                if not np.any(sel):
                    continue
                f = _partial_predicate(pred, clearance=not c_ok, tubes=not t_ok)
                c_ = ch[sel]
                lo[sel], hi[sel] = _bisect(
                    f, pc[c_], ic[c_], omega[c_], omega[c_ + 1], val[c_], tol, n_it
                )
        stats["bisected_on_rays"] = int(np.sum(clear & (tube_ok | (not tubes))))
        stats["bisected_tubes_certified"] = int(np.sum(tube_ok))
    rising = ~val[ch]  # false -> true: the arc starts at hi; true -> false: ends at lo
    t4 = time.perf_counter()
    if polish:
        lo, hi = polish_boundaries(pred, pc[ch], ic[ch], lo, hi, tol, stats)
    bnd = np.where(rising, hi, lo)
    t5 = time.perf_counter()
    stats.update(
        los_s=t2 - t1,
        clearance_s=(t1 - t0) + (t3 - t2),
        bisect_s=t4 - t3,
        polish_s=t5 - t4,
    )
    # assemble per superset arc
    starts: list[list[float]] = [[] for _ in range(base.n_rows)]
    ends: list[list[float]] = [[] for _ in range(base.n_rows)]
    ch_arc = arc_of[ch]
    order = np.argsort(ch_arc, kind="stable")
    ch_first = np.searchsorted(ch_arc[order], np.arange(s0.size + 1))
    for q in range(s0.size):
        r = int(row_of[q])
        cs = order[ch_first[q] : ch_first[q + 1]]
        v_first = bool(val[first[q]])
        v_last = bool(val[last[q]])
        events = [(float(bnd[t]), bool(rising[t])) for t in cs]
        if not events:
            if v_first:
                starts[r].append(float(s0[q]))
                ends[r].append(float(e0[q]))
            continue
        cur = float(s0[q]) if v_first else None
        pieces: list[list[float]] = []
        for w, up in events:
            if up:
                cur = w
            elif cur is not None:
                pieces.append([cur, w])
                cur = None
        if cur is not None:
            pieces.append([cur, float(e0[q])])
        if full[q] and v_first and v_last and len(pieces) >= 2:
            # the first and last pieces meet through omega = 0
            head = pieces.pop(0)
            pieces[-1][1] = head[1] + TWO_PI
        for a_, b_ in pieces:
            starts[r].append(a_)
            ends[r].append(b_)
    return _to_interval_set(starts, ends)


def _to_interval_set(starts: list[list[float]], ends: list[list[float]]) -> IntervalSet:
    """Rows of arcs -> IntervalSet: starts in [0, 2 pi), ascending, ends >= starts.

    Ties keep the order of the lists (a stable sort within each row).
    """
    n_rows = len(starts)
    sizes = np.fromiter((len(ss) for ss in starts), dtype=np.int64, count=n_rows)
    row = np.repeat(np.arange(n_rows), sizes)
    s = np.fromiter((v for ss in starts for v in ss), dtype=float, count=int(sizes.sum()))
    e = np.fromiter((v for ee in ends for v in ee), dtype=float, count=int(sizes.sum()))
    keep = e - s > 0
    row, s, e = row[keep], s[keep], e[keep]
    shift = np.floor(s / TWO_PI) * TWO_PI
    s, e = s - shift, e - shift
    s = np.where(s >= TWO_PI, s - TWO_PI, s)
    o = np.lexsort((s, row))
    counts = np.bincount(row, minlength=n_rows)
    off = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    return IntervalSet(off, s[o], e[o])
