"""Setup changes checked in the 3D scene while the planner orders the setups.

Between two setups the DMIS program (``docs/dmis.md``) backs the probe out to
the ``GOTO`` one clearance (the plan's ``clearance_mm``, the scene's retract
distance) along the beam from the last measurement, indexes the head, turns
the table and moves the CMM straight to the next setup's first ``GOTO``, then
goes in along the beam. ``gearsight verify`` checks the retract and approach
legs (``Scene.clearance_ok(approach=retract)``) and the retracted moves
(:func:`gearsight.sight.setup_change.setup_change`); :class:`SetupChanges`
makes the same calls, so that the sequencer
(:func:`gearsight.planning.setup_order.order_setups`) can forbid an order whose
change does not clear. When a change does not clear as the program makes
it, the route via a safe height is tried (:data:`LIFTS_MM`: straight up,
index and table move there, across, straight down;
:func:`~gearsight.sight.setup_change.setup_change` with ``lift``), which the
plan records as the entered setup's ``lift_mm`` and the program, the time
model and verify follow. A change depends only on the two end poses, so the
result is cached by (head index, table angle, point) of both ends.
"""

from __future__ import annotations

import math

import numpy as np

from gearsight.geometry.frames import rotate_z
from gearsight.geometry.points import InspectionPoints
from gearsight.planning.plan_model import FORBIDDEN_S, Setup
from gearsight.planning.timing import cmm_move_time
from gearsight.sight.head import IndexPositions
from gearsight.sight.setup_change import HeadPose, setup_change

#: Safe heights (mm above the retracted poses) tried in turn for a change that does not
#: clear; assumed within the CMM's z travel above a gear on a rotary table.
LIFTS_MM = (50.0, 100.0, 200.0)


class SetupChanges:
    """The moves from the end of one setup to the start of another, checked and cached.

    Parameters
    ----------
    scene : Scene
        The scene of the exact windows; its check settings give the clearance
        and the retract distance (mm).
    points : InspectionPoints
    index : IndexPositions
        ``a`` and ``o`` of shape (m, 3), machine frame; ``A``, ``B`` (rad, NaN
        for explicit vectors).
    standoff : float
        Probe standoff (mm).
    """

    def __init__(self, scene, points: InspectionPoints, index: IndexPositions, standoff: float):
        self.scene = scene
        self.points = points
        self.index = index
        self.standoff = float(standoff)
        self.retract = float(scene.spec.check.retract)
        self._cache: dict[tuple, float | None] = {}
        self._ends: dict[tuple, bool] = {}
        #: Setup changes checked in the scene (count).
        self.checked = 0

    def _end(self, i: int, omega: float, point: int) -> HeadPose:
        """The retracted pose (machine frame) at measurement ``point`` from index ``i`` at omega."""
        a, o = self.index.a[i], self.index.o[i]
        ref = rotate_z(self.points.position[point], omega) - (self.standoff + self.retract) * a
        A, B = float(self.index.A[i]), float(self.index.B[i])
        ab = (A, B) if math.isfinite(A) and math.isfinite(B) else None
        return HeadPose(ref, a, o, ab, float(omega))

    def _leg_ok(self, i: int, omega: float, point: int) -> bool:
        """Whether the retract (or approach) leg along the beam at that end keeps the clearance."""
        key = (i, float(omega), int(point))
        if key not in self._ends:
            a_g = rotate_z(self.index.a[i], -omega)
            o_g = rotate_z(self.index.o[i], -omega)
            ref = self.points.position[point] - self.standoff * a_g
            ok = self.scene.clearance_ok(ref[None], a_g[None], o_g[None], approach=self.retract)
            self._ends[key] = bool(np.all(ok))
        return self._ends[key]

    def route(self, s: Setup, t: Setup) -> float | None:
        """The route of the change from setup s (its last point) to setup t (its first).

        The retract leg at s's end, the head index, the table rotation, the
        straight CMM move and the approach leg at t's start must all keep the
        scene's clearance, as ``gearsight verify`` checks them.

        Returns
        -------
        float or None
            0.0 when the change clears as the program makes it, else the
            least safe height of :data:`LIFTS_MM` (mm) whose route clears, else
            None (no route clears; the plan fails verify there).
        """
        if not s.points.size or not t.points.size:
            return 0.0
        u, v = int(s.points[-1]), int(t.points[0])
        wu, wv = float(s.point_omega[-1]), float(t.point_omega[0])
        key = (s.index, wu, u, t.index, wv, v)
        if key not in self._cache:
            got = None
            if self._leg_ok(s.index, wu, u) and self._leg_ok(t.index, wv, v):
                leave, enter = self._end(s.index, wu, u), self._end(t.index, wv, v)
                for lift in (0.0, *LIFTS_MM):
                    if not setup_change(self.scene, leave, enter, lift):
                        got = lift
                        break
            self._cache[key] = got
            self.checked += 1
        return self._cache[key]

    def clear(self, s: Setup, t: Setup) -> bool:
        """Whether the change from s to t clears as the program makes it (no safe height)."""
        return self.route(s, t) == 0.0

    def unclear(self, seq: list[Setup]) -> list[int]:
        """Positions k of ``seq`` whose change from ``seq[k]`` to ``seq[k + 1]`` no route clears."""
        return [k for k in range(len(seq) - 1) if self.route(seq[k], seq[k + 1]) is None]

    def extra_time(self, s: Setup, t: Setup, times) -> float:
        """Time (s) the change's route takes beyond the plain one: the lift and the descent.

        :data:`~gearsight.planning.moves.FORBIDDEN_S` when no route clears.
        """
        lift = self.route(s, t)
        if lift is None:
            return FORBIDDEN_S
        return 2.0 * float(cmm_move_time(lift, times)) if lift > 0 else 0.0
