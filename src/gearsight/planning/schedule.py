"""Ordering and timing of a plan's setups.

The one-direction sweep of the table angles at each head index, the time of
every move (:mod:`~gearsight.planning.timing`) and the synchronised rotary scan of
a profile along the exact smooth path (:mod:`~gearsight.planning.path`).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from gearsight.geometry.frames import rotate_z
from gearsight.geometry.points import InspectionPoints
from gearsight.planning.path import piecewise_path
from gearsight.planning.plan_model import (
    SAME_ANGLE,
    Setup,
)
from gearsight.planning.timing import (
    MachineTimes,
    cmm_move_time,
    head_index_time,
    rotary_index_time,
    rotary_scan_time,
    sampling_time,
)
from gearsight.sight.head import IndexPositions
from gearsight.sight.probe import Probe
from gearsight.sight.windows import (
    TWO_PI,
)

# ---------------------------------------------------------------------------
# sequencing and timing


def _sweep_order(angles: NDArray, start: float) -> tuple[NDArray, int]:
    """Order table angles for a one-direction sweep with the least rotary time.

    Returns the visiting order and the direction (+1 counter-clockwise, -1 clockwise).
    Both directions are tried, each starting after the largest gap, and the one
    whose first move from ``start`` is shorter wins.
    """
    if angles.size <= 1:
        return np.arange(angles.size), 1
    order = np.argsort(angles)
    a = angles[order]
    gaps = np.diff(np.concatenate([a, [a[0] + TWO_PI]]))
    k = int(np.argmax(gaps))
    ccw = np.roll(order, -(k + 1))  # start after the largest gap, go counter-clockwise
    cw = ccw[::-1]
    d_ccw = abs((angles[ccw[0]] - start + math.pi) % TWO_PI - math.pi)
    d_cw = abs((angles[cw[0]] - start + math.pi) % TWO_PI - math.pi)
    return (ccw, 1) if d_ccw <= d_cw else (cw, -1)


def _probe_positions(points: InspectionPoints, pts_idx, omega, a, standoff) -> NDArray:
    """Probe reference points in the machine frame: ``R_z(omega) r - standoff a`` (mm)."""
    p = rotate_z(points.position[pts_idx], omega)
    return p - standoff * a[None, :]


def _gotos(points: InspectionPoints, s: Setup, index: IndexPositions, probe: Probe, c: float):
    """The setup's first and last ``GOTO`` points (probe reference, machine frame, mm)."""
    a = index.a[s.index]
    ends = s.points[[0, -1]]
    ref = _probe_positions(points, ends, s.point_omega[[0, -1]], a, probe.standoff)
    return ref[0] - c * a, ref[1] - c * a


def setup_transit_time(
    setups: list[Setup],
    points: InspectionPoints,
    index: IndexPositions,
    probe: Probe,
    times: MachineTimes,
    clearance_mm: float,
) -> float:
    """Time (s) of the CMM moves from each setup's last ``GOTO`` to the next one's first.

    The straight move the DMIS program commands between setups, after the
    head index and the table move: the distance its ``GOTO`` points are apart
    in the machine frame (``docs/dmis.md``); with the setup's ``lift_mm``, the
    move up and the move down as well. These moves depend on the order of
    the setups, so the sequencing bound counts them as travel bounded by 0.
    """
    live = [s for s in setups if s.points.size]
    ends = [_gotos(points, s, index, probe, clearance_mm) for s in live]
    d = [np.linalg.norm(b[0] - a[1]) for a, b in zip(ends[:-1], ends[1:], strict=True)]
    lifts = np.array([s.lift_mm for s in live[1:]], float)
    t = float(np.sum(cmm_move_time(np.asarray(d, float), times))) if d else 0.0
    return t + 2.0 * float(np.sum(np.where(lifts > 0, cmm_move_time(lifts, times), 0.0)))


def time_plan(
    setups: list[Setup],
    points: InspectionPoints,
    index: IndexPositions,
    probe: Probe,
    times: MachineTimes,
    clearance_mm: float,
    legs: list | None = None,
) -> tuple[dict[str, float], dict[str, int], NDArray]:
    """Time breakdown of an ordered list of setups: the moves the DMIS program commands.

    The table starts at omega = 0 and the head at no index position. Every
    change of head index costs one head index; every change of table angle one
    rotary index (``timing.rotary_index_time``). The CMM moves are those of
    the program (``docs/dmis.md``, :func:`gearsight.outputs.dmis.writer.build_program`):
    each setup is entered along the beam from its first ``GOTO``, one
    ``clearance_mm`` back from the first point, and left to its last
    ``GOTO``; from one setup's last ``GOTO`` the CMM moves straight to the
    next one's first (after the head index and the table move), or, for a
    setup with ``lift_mm``, up by that height, across and down; within a
    fixed setup the probe moves straight from the last point of one profile to
    the first of the next when the setup has ``direct_moves`` (the planner
    checked those moves clear), else out to a ``GOTO``, straight to the next
    ``GOTO`` and in. A profile is sampled point by point (3 ms per point by
    default), at the CMM's pace along the profile when that is slower; a
    rotary scan takes ``timing.rotary_scan_time``.

    Parameters
    ----------
    legs : list, optional
        When given, one record ``(kind, targets, seconds)`` per timed move is
        appended, in program order: ``targets`` (shape (k, 3), mm) are the
        sensor's measuring points the move goes through, ending where it
        ends, in the gear frame at omega = 0 (the DMIS program's part
        coordinates); the moves' ``seconds`` add up to ``cmm_travel`` plus
        ``sampling`` (and the rotary scans' time). Kinds: ``"to the first
        GOTO"`` (0 s, from wherever the machine is), ``"lift"``,
        ``"between setups"``, ``"descent"``, ``"in"``, ``"profile"`` (the
        points after the first), ``"direct"``, ``"out"``, ``"GOTO to GOTO"``,
        ``"rotary scan"``.

    Returns
    -------
    totals : dict
        Seconds: ``head_index``, ``rotary``, ``cmm_travel``, ``sampling``, ``total``.
    counts : dict
        ``head_indexes``, ``table_positions``, ``setups``, ``scans``, ``points``,
        ``rotary_scans``.
    measurement_time : ndarray, shape (n_points,)
        When each point is sampled (s from the start; NaN if not measured).
    """
    t_head = t_rot = t_cmm = t_samp = 0.0
    n_head = n_table = n_rot_scans = 0
    clock = 0.0
    when = np.full(len(points), np.nan)
    cur_index, cur_omega = None, 0.0
    last_goto = None
    t_c = float(cmm_move_time(clearance_mm, times))  # one leg along the beam to or from a GOTO

    def leg(kind: str, pts_idx, omega, back: float, dt: float) -> None:
        if legs is not None:
            p = points.position[np.atleast_1d(pts_idx)]
            if back:
                om = np.broadcast_to(np.asarray(omega, float), (p.shape[0],))
                p = p - back * rotate_z(np.broadcast_to(a, p.shape), -om)
            legs.append((kind, p, dt))

    for s in setups:
        if s.index != cur_index:
            dt = float(head_index_time(1, times))
            t_head += dt
            clock += dt
            n_head += 1
            cur_index = s.index
        first_omega = float(s.point_omega[0]) if s.points.size else s.table_angle
        if abs((first_omega - cur_omega + math.pi) % TWO_PI - math.pi) > SAME_ANGLE:
            dt = float(rotary_index_time(first_omega - cur_omega, times))
            t_rot += dt
            clock += dt
            n_table += 1
        a = index.a[s.index]
        if not s.points.size:
            continue
        probe_pts = _probe_positions(points, s.points, s.point_omega, a, probe.standoff)
        goto_in, goto_out = _gotos(points, s, index, probe, clearance_mm)
        w0, w1 = s.point_omega[0], s.point_omega[-1]
        if last_goto is None:
            leg("to the first GOTO", s.points[0], w0, clearance_mm, 0.0)
            dt = 0.0
        elif s.lift_mm > 0:  # up from the last GOTO, across above this one's, down
            t_h = float(cmm_move_time(s.lift_mm, times))
            up = np.array([0.0, 0.0, s.lift_mm])
            dt = float(cmm_move_time(np.linalg.norm(goto_in - last_goto), times))
            if legs is not None:
                legs.append(("lift", legs[-1][1][-1:] + up, t_h))
            leg("between setups", s.points[0], w0, clearance_mm, dt)
            if legs is not None:
                legs[-1] = (legs[-1][0], legs[-1][1] + up, dt)
            leg("descent", s.points[0], w0, clearance_mm, t_h)
            dt += 2 * t_h
        else:  # from the last setup's GOTO, straight to this one's
            dt = float(cmm_move_time(np.linalg.norm(goto_in - last_goto), times))
            leg("between setups", s.points[0], w0, clearance_mm, dt)
        leg("in", s.points[0], w0, 0.0, t_c)
        leg("out", s.points[-1], w1, clearance_mm, t_c)  # moved to the end below
        out_leg = legs.pop() if legs is not None else None
        dt += 2 * t_c  # in from the first GOTO, out to the last
        t_cmm += dt
        clock += dt
        last_goto = goto_out
        if s.kind == "rotary_scan":
            n_rot_scans += 1
            sweep = float(np.sum(np.abs(np.diff(s.point_omega))))
            dt = float(rotary_scan_time(sweep, s.points.size, times))
            samp = float(sampling_time(s.points.size, times))
            t_samp += samp
            t_rot += dt - samp
            when[s.points] = clock + np.linspace(0, dt, s.points.size)
            clock += dt
            leg("rotary scan", s.points[1:], s.point_omega[1:], 0.0, dt)
            if out_leg is not None:
                legs.append(out_leg)
            cur_omega = float(s.point_omega[-1]) % TWO_PI
            continue
        # fixed setup: scans one after the other, the CMM moving along each profile
        pos = 0
        for k, sc in enumerate(s.scans):
            n_sc = int(np.sum(points.scan[s.points] == sc))
            seg = probe_pts[pos : pos + n_sc]
            if k > 0:
                dt = float(cmm_move_time(np.linalg.norm(seg[0] - probe_pts[pos - 1]), times))
                q0, q1 = s.points[pos - 1], s.points[pos]
                if s.direct_moves:
                    leg("direct", q1, s.table_angle, 0.0, dt)
                else:  # out to the GOTO, straight to the next GOTO, in
                    leg("out", q0, s.table_angle, clearance_mm, t_c)
                    leg("GOTO to GOTO", q1, s.table_angle, clearance_mm, dt)
                    leg("in", q1, s.table_angle, 0.0, t_c)
                    dt += 2 * t_c
                t_cmm += dt
                clock += dt
            length = float(np.sum(np.linalg.norm(np.diff(seg, axis=0), axis=1)))
            samp = float(sampling_time(n_sc, times))
            move = float(cmm_move_time(length, times))
            dt = max(samp, move)
            t_samp += samp
            t_cmm += dt - samp
            when[s.points[pos : pos + n_sc]] = clock + np.linspace(0, dt, n_sc)
            clock += dt
            leg("profile", s.points[pos + 1 : pos + n_sc], s.table_angle, 0.0, dt)
            pos += n_sc
        if out_leg is not None:
            legs.append(out_leg)
        cur_omega = s.table_angle
    totals = {
        "head_index": t_head,
        "rotary": t_rot,
        "cmm_travel": t_cmm,
        "sampling": t_samp,
        "total": t_head + t_rot + t_cmm + t_samp,
    }
    counts = {
        "head_indexes": n_head,
        "table_positions": n_table,
        "setups": len(setups),
        "scans": sum(len(s.scans) for s in setups),
        "points": int(sum(s.points.size for s in setups)),
        "rotary_scans": n_rot_scans,
    }
    return totals, counts, when


def _sequence(setups: list[Setup], index: IndexPositions) -> list[Setup]:
    """Group setups by head index and sweep each group's table angles in one direction."""
    groups: dict[int, list[Setup]] = {}
    for s in setups:
        groups.setdefault(s.index, []).append(s)
    # visit head positions in order of tilt then rotation (small head moves)
    keys = sorted(
        groups,
        key=lambda i: (np.nan_to_num(index.A[i], nan=0.0), np.nan_to_num(index.B[i], nan=0.0), i),
    )
    out: list[Setup] = []
    cur = 0.0
    for i in keys:
        g = groups[i]
        ang = np.array([s.table_angle for s in g])
        order, _ = _sweep_order(ang, cur)
        for j in order:
            out.append(g[j])
        cur = float(out[-1].point_omega[-1]) if out[-1].points.size else cur
    return out


# ---------------------------------------------------------------------------
# the optimal planner


def _scan_rows(points: InspectionPoints) -> list[NDArray[np.int64]]:
    order = np.argsort(points.scan, kind="stable")
    bounds = np.searchsorted(points.scan[order], np.arange(points.scans.shape[0] + 1))
    return [order[bounds[s] : bounds[s + 1]] for s in range(points.scans.shape[0])]


def _rotary_scan_setup(points, iv, rows, i, c_omega=1.0, c_v=1e-6):
    """A synchronised rotary scan of one scan from index position i, or None.

    The table follows the globally optimal smooth path through the points'
    window pieces (eq 2 with a small pull to the centres), unwrapped so that
    consecutive pieces are within half a turn.
    """
    pieces, centres = [], []
    ref = None
    for p in rows:
        arcs = iv.row(int(p))
        if arcs.shape[0] == 0:
            return None
        if ref is None:
            ref = float(np.mean(arcs[0]))
        c = (arcs.mean(axis=1) - ref + math.pi) % TWO_PI - math.pi + ref
        shift = c - arcs.mean(axis=1)
        pieces.append(arcs + shift[:, None])
        centres.append(float(c[np.argmin(np.abs(c - ref))]))
    res = piecewise_path(pieces, np.array(centres), c_omega, c_v)
    om = np.asarray(res.omega, float)
    return Setup(
        index=i,
        table_angle=float(om[0] % TWO_PI),
        kind="rotary_scan",
        scans=[int(points.scan[rows[0]])],
        points=np.asarray(rows, np.int64),
        point_omega=om % TWO_PI,
    )
