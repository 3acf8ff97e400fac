"""The CMM moves a DMIS program commands within a setup (``docs/dmis.md``).

The part program (:func:`gearsight.outputs.dmis.writer.build_program`)
measures the profiles of a fixed setup one after the other. For each profile
(a run of consecutive measurements on one tooth, flank and section,
:func:`profile_runs`) it commands

1. a ``GOTO`` to the first point's measuring pose moved back by the
   clearance ``c`` along the beam (``ref - c a``);
2. a ``PTMEAS`` of every point: the controller moves to the point's pose
   backed off by the approach distance ``p`` (``ref - p a``), measures at
   ``ref``, and backs off by the retract distance ``r`` (``ref - r a``);
3. a ``GOTO`` back out by ``c`` from the last point;

and moves straight from that ``GOTO`` to the next profile's first one. In a
setup whose plan says ``profile_moves = "direct"`` (the planner checked those
moves clear) the program leaves out the ``GOTO`` between two profiles: after
the last ``PTMEAS`` of one profile (the probe backed off by ``r``) the next
``PTMEAS`` moves straight to the next profile's first approach point
(``ref - p a``) and measures, the same legs as between two points of a
profile (:data:`DIRECT`). With
the table at rest the gear frame is fixed in the machine, the head index is
fixed, so each command moves a rigid probe along one straight segment of its
reference point: the segments :func:`setup_segments` lists, in the order the
program runs them. A synchronised rotary scan is written as table steps with
the sensor at rest between straight moves: :func:`rotary_segments`. Nothing
here depends on the planner or on the writer; both they and ``gearsight
verify`` take the path from here.
"""

from __future__ import annotations

from collections.abc import Hashable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

#: Default ``SNSET/APPRCH``, ``SNSET/RETRCT`` and ``GOTO`` distances of the program (mm);
#: :class:`gearsight.outputs.dmis.writer.ExportOptions` takes its defaults from here.
APPROACH_MM, RETRACT_MM, CLEARANCE_MM = 2.0, 2.0, 10.0

#: The legs of a profile's path, as :class:`Segment` names them.
INTO, BETWEEN, OUT, PROFILE_TO_PROFILE, DIRECT = (
    "into the profile",
    "between points",
    "out of the profile",
    "profile to profile",
    "direct to the next profile",
)


@dataclass(frozen=True)
class Segment:
    """One straight move of the probe's reference point, gear frame at the setup's angle.

    Attributes
    ----------
    start, end : ndarray, shape (3,)
        Reference point (laser exit) where the move starts and ends (mm).
    leg : str
        :data:`INTO`, :data:`BETWEEN`, :data:`OUT`, :data:`PROFILE_TO_PROFILE`
        or :data:`DIRECT`.
    profile : int
        The profile (index into the runs of :func:`profile_runs`) the leg
        belongs to; for :data:`PROFILE_TO_PROFILE` and :data:`DIRECT` the
        profile it enters.
    measurement : int
        The measurement (row of the poses) the leg starts from, or for
        :data:`INTO` the one it ends at.
    """

    start: NDArray[np.float64]
    end: NDArray[np.float64]
    leg: str
    profile: int
    measurement: int


def profile_runs(keys: Sequence[Hashable]) -> list[list[int]]:
    """Runs of consecutive equal keys: the profiles a DMIS program measures one by one.

    Parameters
    ----------
    keys : sequence
        One key per measurement, e.g. ``(tooth, flank, section)``.

    Returns
    -------
    list of list of int
        The rows of each run, in order.
    """
    runs: list[list[int]] = []
    prev: object = object()
    for j, key in enumerate(keys):
        if not runs or key != prev:
            runs.append([])
            prev = key
        runs[-1].append(j)
    return runs


def _collinear(p: NDArray, q: NDArray, leg: str, prof: int, row: int, out: list) -> None:
    if np.any(p != q):
        out.append(Segment(p, q, leg, prof, row))


def setup_segments(
    ref: ArrayLike,
    a: ArrayLike,
    runs: list[list[int]],
    approach: float,
    retract: float,
    clearance: float,
    direct: Sequence[bool] | None = None,
) -> list[Segment]:
    """The straight segments the DMIS program moves the probe along in one fixed setup.

    Parameters
    ----------
    ref : array_like, shape (n, 3)
        Measuring poses' reference points, gear frame (mm), one per measurement.
    a : array_like, shape (3,) or (n, 3)
        Beam direction, gear frame (unit); one direction in a fixed setup.
    runs : list of list of int
        The profiles, rows of ``ref`` (:func:`profile_runs`), in program order.
    approach, retract, clearance : float
        ``SNSET/APPRCH``, ``SNSET/RETRCT`` and the ``GOTO`` distance (mm).
    direct : sequence of bool, optional
        One per run: whether the program enters it straight from the
        previous run's last point (:data:`DIRECT`) rather than through the
        two ``GOTO`` points; the first run's flag is ignored. Default: all False.

    Returns
    -------
    list of Segment
        In program order; a zero-length move is left out. The path starts at
        the first profile's ``GOTO`` and ends at the last one's.
    """
    ref = np.atleast_2d(np.asarray(ref, float))
    a = np.broadcast_to(np.asarray(a, float), ref.shape)
    flags = [False] * len(runs) if direct is None else [bool(x) for x in direct]
    if len(flags) != len(runs):
        raise ValueError(f"direct has {len(flags)} flags for {len(runs)} runs")
    out: list[Segment] = []
    for k, rows in enumerate(runs):
        i0 = rows[0]
        if k and flags[k]:  # the next PTMEAS: back off, straight to the approach point, in
            i = runs[k - 1][-1]
            back, ahead = ref[i] - retract * a[i], ref[i0] - approach * a[i0]
            _collinear(ref[i], back, DIRECT, k, i, out)
            _collinear(back, ahead, DIRECT, k, i, out)
            _collinear(ahead, ref[i0], DIRECT, k, i, out)
        else:
            goto_in = ref[i0] - clearance * a[i0]
            if k:
                i = runs[k - 1][-1]
                _collinear(ref[i], ref[i] - retract * a[i], OUT, k - 1, i, out)
                _collinear(ref[i] - retract * a[i], ref[i] - clearance * a[i], OUT, k - 1, i, out)
                _collinear(ref[i] - clearance * a[i], goto_in, PROFILE_TO_PROFILE, k, i0, out)
            # GOTO -> approach point -> point, all on the beam through the first pose
            _collinear(goto_in, ref[i0] - approach * a[i0], INTO, k, i0, out)
            _collinear(ref[i0] - approach * a[i0], ref[i0], INTO, k, i0, out)
        for i, j in zip(rows[:-1], rows[1:], strict=True):
            back, ahead = ref[i] - retract * a[i], ref[j] - approach * a[j]
            _collinear(ref[i], back, BETWEEN, k, i, out)
            _collinear(back, ahead, BETWEEN, k, i, out)
            _collinear(ahead, ref[j], BETWEEN, k, i, out)
    if runs:
        i1 = runs[-1][-1]
        _collinear(ref[i1], ref[i1] - retract * a[i1], OUT, len(runs) - 1, i1, out)
        _collinear(ref[i1] - retract * a[i1], ref[i1] - clearance * a[i1], OUT, len(runs) - 1,
                   i1, out)  # fmt: skip
    return out


#: The leg of a synchronised rotary scan's program in which the table turns with the probe at rest.
TABLE_STEP = "table step"


@dataclass(frozen=True)
class RotarySegment:
    """One move of a rotary scan's program, in the machine frame.

    Either a straight move of the probe's reference point with the table at
    rest (``omega0 == omega1``), or a table step (:data:`TABLE_STEP`): the
    table turns from ``omega0`` to ``omega1`` with the probe at rest
    (``start == end``).

    Attributes
    ----------
    start, end : ndarray, shape (3,)
        Reference point (laser exit), machine frame (mm).
    omega0, omega1 : float
        Table angle at the start and at the end (rad).
    leg : str
        :data:`INTO`, :data:`BETWEEN`, :data:`TABLE_STEP` or :data:`OUT`.
    measurement : int
        The measurement (row) the move starts from, or for :data:`INTO` the
        one it ends at.
    """

    start: NDArray[np.float64]
    end: NDArray[np.float64]
    omega0: float
    omega1: float
    leg: str
    measurement: int


def rotary_segments(
    ref: ArrayLike,
    a: ArrayLike,
    omega: ArrayLike,
    approach: float,
    retract: float,
    clearance: float,
) -> list[RotarySegment]:
    """The moves the DMIS program makes for one synchronised rotary scan, in order.

    The writer (:func:`gearsight.outputs.dmis.writer.build_program`) does not
    drive the table and the CMM together: it writes, for each point, a
    ``ROTAB`` to the point's table angle (when it differs from the last) and a
    ``PTMEAS``. So the probe goes in along the beam from the ``GOTO`` one
    clearance back from the first point, and after each point's ``PTMEAS``
    (backed off by the retract distance) the table steps to the next angle
    with the probe at rest in the machine frame, the CMM moves straight to
    the next point's approach point and measures; after the last point the
    probe goes out to the ``GOTO``.

    Parameters
    ----------
    ref : array_like, shape (n, 3)
        Reference points at the measuring poses, machine frame (mm).
    a : array_like, shape (3,)
        Beam direction, machine frame (the head index is fixed).
    omega : array_like, shape (n,)
        Table angle of each point (rad).
    approach, retract, clearance : float
        ``SNSET/APPRCH``, ``SNSET/RETRCT`` and the ``GOTO`` distance (mm).

    Returns
    -------
    list of RotarySegment
        Zero-length straight moves and zero table steps are left out.
    """
    ref = np.atleast_2d(np.asarray(ref, float))
    a = np.asarray(a, float)
    w = np.asarray(omega, float)
    out: list[RotarySegment] = []

    def line(p, q, wk, leg, row):
        if np.any(p != q):
            out.append(RotarySegment(p, q, float(wk), float(wk), leg, row))

    line(ref[0] - clearance * a, ref[0] - approach * a, w[0], INTO, 0)
    line(ref[0] - approach * a, ref[0], w[0], INTO, 0)
    for i in range(ref.shape[0] - 1):
        back, ahead = ref[i] - retract * a, ref[i + 1] - approach * a
        line(ref[i], back, w[i], BETWEEN, i)
        if w[i + 1] != w[i]:
            out.append(RotarySegment(back, back, float(w[i]), float(w[i + 1]), TABLE_STEP, i))
        line(back, ahead, w[i + 1], BETWEEN, i)
        line(ahead, ref[i + 1], w[i + 1], BETWEEN, i)
    n = ref.shape[0] - 1
    line(ref[n], ref[n] - retract * a, w[n], OUT, n)
    line(ref[n] - retract * a, ref[n] - clearance * a, w[n], OUT, n)
    return out
