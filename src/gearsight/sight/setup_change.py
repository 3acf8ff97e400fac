"""Clearance of the moves between setups, done while the probe is retracted.

Between two setups the machine does what the DMIS program does
(``docs/dmis.md``): from the ``GOTO`` one clearance back along the beam from
the last measurement, index the head with the CMM at rest, turn the table the
shorter way, then move the CMM straight to the next setup's first ``GOTO``.
:func:`setup_change` samples those moves finely enough that no probe point
travels more than :data:`MOVE_STEP_MM` between two checked sub-poses. Both the
planner (:mod:`gearsight.planning.setup_changes`, which orders the setups so
that every change clears) and ``gearsight verify``
(:mod:`gearsight.jobs.verify_moves`) call it; neither imports the other.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class HeadPose:
    """The probe where a setup is left or entered, retracted, in the machine frame.

    Attributes
    ----------
    ref : ndarray, shape (3,)
        Reference point (laser exit), retracted along ``-a`` (mm).
    a, o : ndarray, shape (3,)
        Approach and orientation vectors.
    ab : tuple of float or None
        Head tilt A and rotation B (rad), or None for an explicit (a, o).
    omega : float
        Table angle (rad).
    """

    ref: NDArray[np.float64]
    a: NDArray[np.float64]
    o: NDArray[np.float64]
    ab: tuple[float, float] | None
    omega: float


#: Largest distance (mm) any probe point moves between two sampled sub-poses of a move.
MOVE_STEP_MM = 0.5


def _head_rotations(leave: HeadPose, enter: HeadPose, m: int) -> NDArray[np.float64]:
    """Rotation matrices, shape (m + 1, 3, 3), taking the leaving (a, o) through the index.

    With both A/B known the head turns both axes together, linearly in A and
    B (``machine_from_probe = rot_z(B) rot_x(A)``, ``docs/conventions.md``);
    otherwise the probe frame turns about one axis (slerp).
    """
    from gearsight.geometry.frames import rot_x, rot_z

    t = np.linspace(0.0, 1.0, m + 1)
    if leave.ab is not None and enter.ab is not None:
        (a0, b0), (a1, b1) = leave.ab, enter.ab
        m_t = rot_z(b0 + t * (b1 - b0)) @ rot_x(a0 + t * (a1 - a0))
        return m_t @ (rot_z(np.array(b0)) @ rot_x(np.array(a0))).T
    from scipy.spatial.transform import Rotation, Slerp

    frames = [np.column_stack([p.a, p.o, np.cross(p.a, p.o)]) for p in (leave, enter)]
    rel = Rotation.from_matrix(np.stack([np.eye(3), frames[1] @ frames[0].T]))
    return Slerp([0.0, 1.0], rel)(t).as_matrix()


def _index_angle(leave: HeadPose, enter: HeadPose) -> float:
    """Upper bound of the angle (rad) the probe turns through during the index."""
    if leave.ab is not None and enter.ab is not None:
        return abs(enter.ab[0] - leave.ab[0]) + abs(enter.ab[1] - leave.ab[1])
    f0, f1 = (np.column_stack([p.a, p.o, np.cross(p.a, p.o)]) for p in (leave, enter))
    return float(np.arccos(np.clip(0.5 * (np.trace(f1 @ f0.T) - 1.0), -1.0, 1.0)))


def setup_change(
    scene, leave: HeadPose, enter: HeadPose, lift: float = 0.0
) -> list[tuple[str, float, str]]:
    """Clearance of the moves from one setup to the next, done while retracted.

    The machine does what the DMIS program (``docs/dmis.md``) does between
    setups, from the retract of the last measurement of the setup left:

    1. **head index** from (a, o) to (a', o') with the CMM at rest: the tilt
       joint (pivot) stays put and the probe turns about it, at the old table
       angle omega;
    2. **table rotation** from omega to omega', the shorter way (``ROTAB
       ... SHORT``), with the probe at rest in the machine frame;
    3. **CMM move** in a straight line to the approach (retracted) pose of
       the first measurement of the next setup.

    Each stage is checked against gear, fixture and table in the gear frame.
    Stages 1 and 2 are sampled so that no probe point moves more than
    :data:`MOVE_STEP_MM` between sub-poses (the probe's reach times the turn
    angle for the index, the probe's radius bound times the table turn for
    the rotation), and each sub-pose must clear by the clearance plus half
    that step, which bounds the whole motion; stage 3 is a translation,
    marched exactly by :meth:`gearsight.sight.scene.Scene.clearance_ok`.

    Parameters
    ----------
    scene : Scene
    leave, enter : HeadPose
        The retracted poses where the setup is left and the next entered.
    lift : float
        When positive, the route via a safe height (mm): the CMM first moves
        the probe straight up by ``lift`` (machine +z, away from table,
        fixture and gear), indexes and turns the table there, moves straight
        to ``lift`` above the next setup's pose and straight down to it; the
        two vertical moves are checked as straight moves too (stages
        ``"lift"`` and ``"descent"``).

    Returns
    -------
    list of (stage, distance, parts)
        Empty, or the first stage that does not keep the clearance (the later
        ones start from where it fails): its name, the least distance found
        over its failing sub-poses (mm; negative: the parts overlap) and the
        closest probe and environment parts there. For the straight move the
        distance is that of its ends, the move passing closer in between.
    """
    from gearsight.geometry.frames import rotate_z

    geo = scene.geometry
    c = scene.spec.check.clearance
    out: list[tuple[str, float, str]] = []
    up = np.array([0.0, 0.0, float(lift)])

    def check(stage, ref_m, a_m, o_m, omega, step, sweep=None) -> bool:
        ref_g, a_g, o_g = (rotate_z(v, -omega) for v in (ref_m, a_m, o_m))
        sw = None if sweep is None else rotate_z(sweep, -omega)
        ok = scene.clearance_ok(ref_g, a_g, o_g, sweep=sw, clearance=c + 0.5 * step)
        if np.all(ok):
            return True
        bad = np.nonzero(~ok)[0]
        bad = bad[np.linspace(0, bad.size - 1, min(bad.size, 16)).astype(int)]
        end = bad if sweep is None else np.array([0])
        d, who = scene.clearance_exact(ref_g[end], a_g[end], o_g[end])
        if sweep is not None:  # the least distance along a straight move, from its end too
            d1, who1 = scene.clearance_exact(ref_g + sw, a_g, o_g)
            d, who = np.r_[d, d1], [*who, *who1]
        j = int(np.argmin(d))
        out.append((stage, float(d[j]), who[j]))
        return False

    if lift > 0:  # 0. straight up to the safe height
        if not check(
            "lift", leave.ref[None], leave.a[None], leave.o[None], np.array([leave.omega]), 0.0,
            sweep=up[None],
        ):  # fmt: skip
            return out
        leave = HeadPose(leave.ref + up, leave.a, leave.o, leave.ab, leave.omega)
        final = enter
        enter = HeadPose(enter.ref + up, enter.a, enter.o, enter.ab, enter.omega)
    # 1. head index about the fixed pivot, at the old table angle
    pivot = geo.pivot(leave.ref, leave.a, leave.o)
    angle = _index_angle(leave, enter)
    m = max(1, math.ceil(geo.reach * angle / MOVE_STEP_MM))
    rot = _head_rotations(leave, enter, m)
    a_t, o_t = rot @ leave.a, rot @ leave.o
    ref_t = pivot - 0.5 * geo.baseline * o_t + (geo.body.length + geo.body.extension_length) * a_t
    w = np.full(m + 1, leave.omega)
    if angle > 0 and not check("head index", ref_t, a_t, o_t, w, geo.reach * angle / m):
        return out  # the later stages start from where the probe is stuck
    # 2. table rotation with the probe at rest
    ref1 = ref_t[-1]
    dw = (enter.omega - leave.omega + math.pi) % (2 * math.pi) - math.pi
    rho = float(scene.probe_radius_bound(ref1[None])[0])
    m = max(1, math.ceil(abs(dw) * rho / MOVE_STEP_MM))
    w = leave.omega + np.linspace(0.0, 1.0, m + 1) * dw
    n = w.size
    if dw != 0 and not check(
        "table rotation",
        np.broadcast_to(ref1, (n, 3)),
        np.broadcast_to(enter.a, (n, 3)),
        np.broadcast_to(enter.o, (n, 3)),
        w,
        abs(dw) * rho / m,
    ):
        return out
    # 3. straight CMM move to the next setup's approach pose
    if not check(
        "CMM move to the next setup",
        ref1[None],
        enter.a[None],
        enter.o[None],
        np.array([enter.omega]),
        0.0,
        sweep=(enter.ref - ref1)[None],
    ):
        return out
    if lift > 0:  # 4. straight down to the next setup's pose
        check(
            "descent", enter.ref[None], final.a[None], final.o[None], np.array([final.omega]),
            0.0, sweep=-up[None],
        )  # fmt: skip
    return out
