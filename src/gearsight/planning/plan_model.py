"""What a plan is: its options, setups, unreachable points and totals.

The planners (:mod:`~gearsight.planning.optimal`, :mod:`~gearsight.planning.paper_plan`)
build a :class:`Plan`; :mod:`gearsight.io.plan_out` writes it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from gearsight.planning.margins import Margins

#: Angles closer than this count as the same table position (rad).
SAME_ANGLE = 1e-9
#: Cost (s) of a CMM move, or a change of setup, that no route makes clear: the sequencer
#: avoids it whenever an order without it exists (:mod:`gearsight.planning.moves`).
FORBIDDEN_S = 1.0e6


@dataclass(frozen=True)
class PlanOptions:
    """Options of the planner.

    Attributes
    ----------
    method : {"optimal", "paper"}
    clearance_mm : float
        Retract and approach distance along the beam around every table or head
        move (mm, assumed 10 mm).
    c_omega, c_v : float
        Weights of the paper's path cost (eq 2) for ``method="paper"``.
    rotary_scans : bool
        Offer synchronised rotary scans where no fixed table angle serves a scan.
    max_rotary_candidates : int
        Index positions tried per scan for a rotary scan (those with the widest
        windows); the cover is optimal over the candidates offered.
    time_limit_s : float
        Time limit of the integer programme (s).
    work_limit : float, optional
        Solve the cover with CP-SAT within this deterministic work budget
        instead of HiGHS within the time limit: the same input then gives the
        same plan whether or not the budget is hit (the proven bound and gap
        are reported either way). Needs the ``ortools`` extra.
    margins : Margins
        Table-angle and region margins (:mod:`gearsight.planning.margins`);
        none by default here, the plan job's defaults otherwise. Windows passed
        to :func:`~gearsight.planning.plan.make_plan` must be those of
        ``tighten_probe(probe, margins.angle)``.
    sequence : bool
        Order the scans and setups for the least travel
        (:mod:`gearsight.planning.sequence`); else keep the sweep order.
    symmetry : bool
        Use the cyclic tooth symmetry when every tooth is inspected alike
        (:mod:`gearsight.planning.cover_symmetric`): one tooth's candidates,
        whole-orbit dominance, and the quotient LP and counting bounds; a
        cover that meets the bound is optimal without the integer programme.
    """

    method: str = "optimal"
    clearance_mm: float = 10.0
    c_omega: float = 10.0
    c_v: float = 1.0
    rotary_scans: bool = True
    max_rotary_candidates: int = 8
    time_limit_s: float = 60.0
    work_limit: float | None = None
    margins: Margins = field(default_factory=Margins.zero)
    sequence: bool = True
    symmetry: bool = True


@dataclass
class Setup:
    """One head index position with the table at one angle (or sweeping).

    Attributes
    ----------
    index : int
        Row of the :class:`IndexPositions`.
    table_angle : float
        omega of a fixed setup (rad, [0, 2 pi)); the first point's omega of a
        rotary scan.
    kind : {"fixed", "rotary_scan"}
    scans : list of int
        Scans measured here, in measuring order.
    points : ndarray of int
        Points measured, in order.
    point_omega : ndarray
        Table angle at each point (rad); constant for a fixed setup.
    arc : tuple of float
        For a fixed setup, the common arc of its scans that holds the angle.
    direct_moves : bool
        For a fixed setup: the planner checked every move from one scan to
        the next in the 3D scene clear (:mod:`gearsight.planning.moves`), so
        the DMIS program moves straight from the last point of one profile
        to the first of the next; False: through the two ``GOTO`` points one
        clearance back along the beam (``docs/dmis.md``).
    lift_mm : float
        The route from the previous setup into this one: 0, as the program
        makes a change (retracted to the ``GOTO``, index, table move,
        straight move); or via a safe height this far above the ``GOTO``
        points (mm), where the plain change does not clear
        (:mod:`gearsight.planning.setup_changes`).
    """

    index: int
    table_angle: float
    kind: str
    scans: list[int]
    points: NDArray[np.int64]
    point_omega: NDArray[np.float64]
    arc: tuple[float, float] = (math.nan, math.nan)
    direct_moves: bool = False
    lift_mm: float = 0.0


@dataclass
class Unreachable:
    """A point that no setup can measure, and why."""

    point: int
    scan: int
    reason: str


@dataclass
class Plan:
    """An ordered inspection plan with its time breakdown."""

    method: str
    setups: list[Setup]
    unreachable: list[Unreachable]
    totals: dict[str, float]
    counts: dict[str, int]
    optimality: dict[str, float | str]
    measurement_time: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    settings: dict[str, float | str] = field(default_factory=dict)
    #: Distance of each point's table angle from the edge of its window (rad,
    #: :func:`gearsight.planning.margins.table_margin`), by point id; NaN where
    #: not measured, empty before :func:`~gearsight.planning.margins.annotate_margins`.
    table_margin: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))

    @property
    def complete(self) -> bool:
        """True when every requested point is measured."""
        return not self.unreachable


# ---------------------------------------------------------------------------


def _settings(options: PlanOptions) -> dict[str, float | str]:
    """Planner settings that later steps (export, verify) need."""
    return {
        "clearance_mm": options.clearance_mm,
        "c_omega": options.c_omega,
        "c_v": options.c_v,
        **options.margins.record(),
    }
