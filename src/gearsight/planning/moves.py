"""CMM moves within a fixed setup, checked in the 3D scene while the planner orders them.

Within a fixed setup the table stands still and the CMM moves the probe, at
one head index, from one measuring pose to the next. ``gearsight verify``
(:class:`gearsight.jobs.verify.Verifier`) checks each such move as a straight
translation of the probe between the two poses, and the move from one setup
to the next as retract (``retract`` mm along ``-a``), straight move between
the retracted poses, approach (:func:`gearsight.sight.setup_change.setup_change`).
The planner checks the same moves with the same scene calls
(:meth:`gearsight.sight.scene.Scene.clearance_ok`), so that the order it picks
passes verify:

* a **direct move** from measuring pose ``P_u`` to ``P_v`` (gear frame,
  ``ref_v - ref_u`` swept from ``P_u``) costs ``cmm_move_time(|ref_v - ref_u|)``;
* when it does not keep the clearance, the **retracted route** (retract from
  ``P_u``, straight move by ``ref_v - ref_u`` from ``P_u - retract a``,
  approach to ``P_v``) costs ``2 cmm_move_time(retract) + cmm_move_time(|ref_v -
  ref_u|)``; the sequencer splits the setup there into two setups at the same
  head index and table angle, which verify checks as a change of setup and
  :func:`gearsight.planning.schedule.time_plan` times with that cost;
* when neither keeps the clearance the move is **forbidden**
  (:data:`~gearsight.planning.plan_model.FORBIDDEN_S`).

The DMIS program (``docs/dmis.md``) drives each route as the planner timed
it (:func:`gearsight.sight.dmis_path.setup_segments`, the path ``gearsight
verify`` checks): a direct move as the next ``PTMEAS`` (back off by the
retract distance from ``P_u``, straight to ``P_v``'s approach point, in),
which the plan records as ``profile_moves = "direct"``; a retracted route,
the boundary of the split setup, through the two ``GOTO`` points one
clearance (the plan's ``clearance_mm``, here the scene's retract distance)
back along the beam. Each route is taken only when those legs keep the
clearance too. With the default distances (approach = retract) the legs of a
move and of its reverse are the same set, so the result stays symmetric.

The gear frame turns with the table, so at one table angle every move is a
translation of a rigid probe; a move and its reverse sweep the same set, and a
retract and an approach the same segment, so each result is symmetric.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from gearsight.geometry.points import InspectionPoints
from gearsight.planning.plan_model import FORBIDDEN_S, Setup
from gearsight.planning.setup_changes import SetupChanges
from gearsight.planning.timing import MachineTimes, cmm_move_time
from gearsight.sight.dmis_path import APPROACH_MM, BETWEEN, OUT, RETRACT_MM, setup_segments
from gearsight.sight.head import IndexPositions
from gearsight.sight.scene_parts import gear_frame_pose

#: Routes of a move: straight between the poses, through the retracted poses, or neither clear.
DIRECT, RETRACTED, FORBIDDEN = 0, 1, 2


class SetupMoves:
    """The in-setup moves of a plan, checked in a 3D scene and cached.

    Parameters
    ----------
    scene : Scene
        The scene the exact windows were computed in (its check settings give
        the clearance and the retract distance, mm).
    points : InspectionPoints
    index : IndexPositions
        ``a`` and ``o`` of shape (m, 3), machine frame.
    standoff : float
        Probe standoff (mm).
    times : MachineTimes
    """

    def __init__(
        self,
        scene,
        points: InspectionPoints,
        index: IndexPositions,
        standoff: float,
        times: MachineTimes,
    ):
        self.scene = scene
        self.points = points
        self.index = index
        self.standoff = float(standoff)
        self.times = times
        self.retract = float(scene.spec.check.retract)
        #: ``SNSET/APPRCH`` and ``SNSET/RETRCT`` of the DMIS program (mm).
        self.approach_mm, self.retract_mm = APPROACH_MM, RETRACT_MM
        self._cache: dict[tuple[int, float, int, int], tuple[float, int]] = {}
        #: Moves checked in the scene (count).
        self.checked = 0
        #: The changes between setups, checked in the same scene.
        self.changes = SetupChanges(scene, points, index, standoff)

    @property
    def retract_cost(self) -> float:
        """Time (s) of the retract and the approach of a retracted route."""
        return 2.0 * float(cmm_move_time(self.retract, self.times))

    def _poses(self, s: Setup, pts: NDArray[np.int64]):
        """Gear-frame poses (ref, a_g, o_g), each shape (k, 3), of points measured at setup s."""
        return gear_frame_pose(
            self.points.position[pts],
            self.index.a[s.index],
            self.index.o[s.index],
            s.table_angle,
            self.standoff,
        )

    def _dmis_path_ok(self, ref_u, ref_v, a_g, o_g, direct: bool) -> NDArray[np.bool_]:
        """Whether the DMIS path from scan end u to scan end v keeps the clearance, shape (k,).

        The segments of two one-point profiles u, v
        (:func:`gearsight.sight.dmis_path.setup_segments`) between them:
        with ``direct`` the program's straight move (back off, to the next
        approach point, in); else out of u to its ``GOTO``, straight to v's
        ``GOTO`` and in.
        """
        segs, owner = [], []
        for k in range(ref_u.shape[0]):
            got = setup_segments(
                np.stack([ref_u[k], ref_v[k]]), a_g[k], [[0], [1]],
                self.approach_mm, self.retract_mm, self.retract, [False, direct],
            )  # fmt: skip
            got = [g for g in got if (g.profile == 1) != (g.leg == OUT) and g.leg != BETWEEN]
            segs.extend(got)
            owner.extend([k] * len(got))
        ok = np.ones(ref_u.shape[0], bool)
        if segs:
            owner = np.array(owner)
            start = np.array([g.start for g in segs])
            sweep = np.array([g.end for g in segs]) - start
            good = self.scene.clearance_ok(start, a_g[owner], o_g[owner], sweep=sweep)
            ok[owner[~good]] = False
        return ok

    def costs(
        self, s: Setup, frm: NDArray[np.int64], to: NDArray[np.int64]
    ) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
        """Time (s) and route of each move from point ``frm[k]`` to point ``to[k]`` at setup s.

        Parameters
        ----------
        s : Setup
            A fixed setup (its head index and table angle).
        frm, to : ndarray of int, shape (k,)
            Rows of the points.

        Returns
        -------
        cost : ndarray, shape (k,)
            The direct move's time when it keeps the clearance, else the
            retracted route's, else :data:`FORBIDDEN_S`.
        route : ndarray of int, shape (k,)
            :data:`DIRECT`, :data:`RETRACTED` or :data:`FORBIDDEN`.
        """
        frm = np.asarray(frm, np.int64)
        to = np.asarray(to, np.int64)
        keys = [
            (s.index, float(s.table_angle), int(min(u, v)), int(max(u, v)))
            for u, v in zip(frm, to, strict=True)
        ]
        todo = sorted({k: i for i, k in enumerate(keys) if k not in self._cache}.values())
        if todo:
            u, v = frm[todo], to[todo]
            ref_u, a_g, o_g = self._poses(s, u)
            ref_v, _, _ = self._poses(s, v)
            sweep = ref_v - ref_u
            direct = self.scene.clearance_ok(ref_u, a_g, o_g, sweep=sweep)
            direct &= self._dmis_path_ok(ref_u, ref_v, a_g, o_g, True)
            cost = np.asarray(cmm_move_time(np.linalg.norm(sweep, axis=1), self.times), float)
            route = np.where(direct, DIRECT, RETRACTED)
            b = np.nonzero(~direct)[0]
            if b.size:
                back = ref_u[b] - self.retract * a_g[b]
                ok = self.scene.clearance_ok(back, a_g[b], o_g[b], sweep=sweep[b])
                ok &= self.scene.clearance_ok(ref_u[b], a_g[b], o_g[b], approach=self.retract)
                ok &= self.scene.clearance_ok(ref_v[b], a_g[b], o_g[b], approach=self.retract)
                ok &= self._dmis_path_ok(ref_u[b], ref_v[b], a_g[b], o_g[b], False)
                cost[b] = np.where(ok, cost[b] + self.retract_cost, FORBIDDEN_S)
                route[b] = np.where(ok, RETRACTED, FORBIDDEN)
            self.checked += len(todo)
            for k, c, r in zip(todo, cost, route, strict=True):
                self._cache[keys[k]] = (float(c), int(r))
        got = [self._cache[key] for key in keys]
        return np.array([g[0] for g in got], float), np.array([g[1] for g in got], np.int64)
