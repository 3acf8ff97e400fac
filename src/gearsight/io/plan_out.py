"""The plan file (JSON, schema in ``docs/formats.md``) and its measurement CSV.

Floats are rounded to fixed decimals and nothing depends on the clock, so the
same inputs give a byte-identical file.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path
from typing import Any

import numpy as np

from gearsight.geometry.flank import FLANK_NAMES
from gearsight.geometry.frames import rotate_z
from gearsight.io.output import _r, csv_chunks, csv_text
from gearsight.sight.probe import orientation_angles
from gearsight.sight.region_margin import region_margin

PLAN_SCHEMA_VERSION = "1.0"


def _vec(v) -> list[float]:
    return [_r(x) for x in v]


def _digest(obj: Any) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True).encode()).hexdigest()[:16]


def _head(index, i: int) -> dict[str, Any]:
    A, B = index.A[i], index.B[i]
    return {
        "index": int(i),
        "A_deg": None if np.isnan(A) else _r(np.degrees(A), 9),
        "B_deg": None if np.isnan(B) else _r(np.degrees(B), 9),
        "a": _vec(index.a[i]),
        "o": _vec(index.o[i]),
    }


def plan_document(
    plan, gear, gear_path, points, index, head_name, probe, times, machine_name, comparison=None
) -> dict[str, Any]:
    """Build the plan document (a JSON-ready dict)."""
    gear_params = {k: v for k, v in dataclasses.asdict(gear).items()}
    probe_params = {
        "standoff_mm": probe.standoff,
        "measuring_range_mm": probe.measuring_range,
        "triangulation_angle": probe.triangulation_angle,
        "region": _plain(dataclasses.asdict(probe.region))
        if dataclasses.is_dataclass(probe.region)
        else repr(probe.region),
        "collision": dataclasses.asdict(probe.collision),
    }
    setups = []
    for k, s in enumerate(plan.setups):
        a, o = index.a[s.index], index.o[s.index]
        p = s.points
        pos_m = rotate_z(points.position[p], s.point_omega)
        n_m = rotate_z(points.normal[p], s.point_omega)
        alpha, phi = orientation_angles(n_m, a, o)
        probe_pos = pos_m - probe.standoff * a
        region_m = region_margin(probe.region, alpha, phi)
        meas = []
        for j, q in enumerate(p):
            m = {
                "point": int(q),
                "tooth": int(points.tooth[q]),
                "flank": FLANK_NAMES[int(points.flank[q])],
                "section": int(points.section[q]),
                "z": _r(points.z[q]),
                "roll": _r(points.roll[q]),
                "position": _vec(points.position[q]),
                "normal": _vec(points.normal[q]),
                "probe_position": _vec(probe_pos[j]),
                "probe_direction": _vec(a),
                "alpha": _r(alpha[j]),
                "phi": _r(phi[j]),
                "time": _r(plan.measurement_time[q], 6),
            }
            if s.kind == "rotary_scan":
                m["table_angle"] = _r(s.point_omega[j])
            m["margin"] = {"region": _r(region_m[j])}
            if plan.table_margin.size:
                m["margin"]["table_angle"] = _r(plan.table_margin[q])
            meas.append(m)
        entry = {
            "setup": k,
            "kind": s.kind,
            "head": _head(index, s.index),
            "table_angle": _r(s.table_angle),
            "scans": [
                {
                    "tooth": int(points.scans[sc, 0]),
                    "flank": FLANK_NAMES[int(points.scans[sc, 1])],
                    "section": int(points.scans[sc, 2]),
                }
                for sc in s.scans
            ],
            "measurements": meas,
        }
        if s.kind == "fixed" and np.isfinite(s.arc[0]):
            entry["common_arc"] = [_r(s.arc[0]), _r(s.arc[0] + s.arc[1])]
        if s.kind == "fixed":
            entry["profile_moves"] = "direct" if s.direct_moves else "clearance"
        if s.lift_mm > 0:
            entry["lift_mm"] = _r(s.lift_mm)
        setups.append(entry)
    unreachable = [
        {
            "point": u.point,
            "tooth": int(points.tooth[u.point]),
            "flank": FLANK_NAMES[int(points.flank[u.point])],
            "section": int(points.section[u.point]),
            "z": _r(points.z[u.point]),
            "roll": _r(points.roll[u.point]),
            "reason": u.reason,
        }
        for u in plan.unreachable
    ]
    doc = {
        "schema_version": PLAN_SCHEMA_VERSION,
        "kind": "gearsight.plan",
        "method": plan.method,
        "units": {"lengths": "mm", "angles": "rad", "times": "s"},
        "frames": {
            "position": "gear frame at omega = 0",
            "normal": "gear frame at omega = 0",
            "probe_position": "machine frame at the setup's table angle",
            "probe_direction": "machine frame",
        },
        "gear": {
            "name": gear.name,
            "file": gear_path,
            "parameters": gear_params,
            "digest": _digest(gear_params),
        },
        "probe": {
            "name": probe.name,
            "source": probe.source,
            "parameters": probe_params,
            "digest": _digest(probe_params),
        },
        "head": {"name": head_name, "index_positions": len(index)},
        "machine": {"name": machine_name, "parameters": dataclasses.asdict(times)},
        "setups": setups,
        "totals": {
            **{f"{k}_s": _r(v, 6) for k, v in plan.totals.items()},
            "counts": dict(plan.counts),
        },
        "optimality": _rounded(plan.optimality),
        "settings": _rounded(plan.settings),
        "complete": plan.complete,
        "unreachable": unreachable,
    }
    if comparison is not None:
        doc["comparison"] = comparison
    return doc


def comparison_record(other) -> dict[str, Any]:
    """The plan file's ``comparison`` object: another plan's totals and counts.

    Parameters
    ----------
    other : gearsight.planning.plan.Plan
        The plan compared with, usually the other method's.

    Returns
    -------
    dict
        ``{method: {"totals": {"<part>_s": s}, "counts": {...}}}``, times rounded to 1 us.
    """
    return {
        other.method: {
            "totals": {f"{k}_s": round(v, 6) for k, v in other.totals.items()},
            "counts": dict(other.counts),
        }
    }


#: Reason given to points that no exact (3D) window holds.
UNREACHABLE_IN_3D = (
    "no index position measures it in 3D (allowable region, line of sight or body "
    "clearance at every table angle)"
)


def name_unreachable_in_3d(windows, plans) -> None:
    """Give the 3D reason to the unreachable points of plans made on exact windows.

    The planner explains unreachable points with the collision-plane
    constraints; a point that no exact window holds gets :data:`UNREACHABLE_IN_3D`
    instead (in place).

    Parameters
    ----------
    windows : gearsight.sight.windows.Windows
        The exact windows the plans were made on.
    plans : iterable of gearsight.planning.plan.Plan
    """
    w = windows
    seen = np.zeros(w.n_points, dtype=bool)
    for c in np.unique(w.index_class):
        seen |= w.base.counts[int(c) * w.n_point_classes + w.point_class] > 0
    for plan in plans:
        for u in plan.unreachable:
            if not seen[u.point]:
                u.reason = UNREACHABLE_IN_3D


def visibility_record(exact) -> dict[str, Any]:
    """The plan file's ``visibility`` object for exact 3D windows (``docs/exact-3d.md``).

    Parameters
    ----------
    exact : gearsight.sight.visibility.ExactWindows
    """
    spec = exact.predicate.scene.spec
    return {
        "mode": "exact",
        "scene": spec.to_dict(),
        "clearance_mm": spec.check.clearance,
        "retract_mm": spec.check.retract,
        "chordal_tolerance_mm": spec.check.chordal_tolerance,
        "sampling_step_rad": exact.step,
        "boundary_tolerance_rad": exact.tol,
        "boundaries": exact.stats.get("boundaries", 0),
        "boundaries_on_analytic_oracle": exact.stats.get("polished", 0),
        # the tubes the windows kept clear (gearsight.sight.thick_sight); 0: a line
        "beam_radius_mm": getattr(exact.predicate.thick, "beam_radius", 0.0),
        "aperture_radius_mm": getattr(exact.predicate.thick, "aperture_radius", 0.0),
    }


def _plain(obj):
    """Arrays inside a dataclass dict as nested lists, for JSON."""
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items()}
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    return obj


def _rounded(obj):
    if isinstance(obj, float):
        return _r(obj, 9) if np.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _rounded(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_rounded(v) for v in obj]
    if isinstance(obj, (np.floating,)):
        return _rounded(float(obj))
    if isinstance(obj, (np.integer,)):
        return int(obj)
    return obj


MEASUREMENT_COLUMNS = [
    "setup",
    "kind",
    "A_deg",
    "B_deg",
    "table_angle",
    "point",
    "tooth",
    "flank",
    "section",
    "z",
    "roll",
    "x",
    "y",
    "z_pos",
    "nx",
    "ny",
    "nz",
    "probe_x",
    "probe_y",
    "probe_z",
    "ax",
    "ay",
    "az",
    "alpha",
    "phi",
    "time",
    "margin_region",
    "margin_table_angle",
]


def _measurement_rows(doc: dict[str, Any]):
    for s in doc["setups"]:
        h = s["head"]
        for m in s["measurements"]:
            yield [
                s["setup"],
                s["kind"],
                h["A_deg"],
                h["B_deg"],
                m.get("table_angle", s["table_angle"]),
                m["point"],
                m["tooth"],
                m["flank"],
                m["section"],
                m["z"],
                m["roll"],
                *m["position"],
                *m["normal"],
                *m["probe_position"],
                *m["probe_direction"],
                m["alpha"],
                m["phi"],
                m["time"],
                m.get("margin", {}).get("region", ""),
                m.get("margin", {}).get("table_angle", ""),
            ]


def measurements_csv_chunks(doc: dict[str, Any], chunk: int | None = None):
    """The text of :func:`measurements_csv`, ``chunk`` rows at a time (bounded memory)."""
    rows = _measurement_rows(doc)
    if chunk is None:
        return csv_chunks(MEASUREMENT_COLUMNS, rows)
    return csv_chunks(MEASUREMENT_COLUMNS, rows, chunk)


def measurements_csv(doc: dict[str, Any]) -> str:
    """One line per measurement of a plan document."""
    return csv_text(MEASUREMENT_COLUMNS, _measurement_rows(doc))


def write_plan(
    doc: dict[str, Any],
    path: str | Path,
    csv_path: str | Path | None = None,
    layout: str = "rows",
) -> None:
    """Write a plan document as JSON, and its measurements as CSV beside it, each atomically.

    Parameters
    ----------
    doc : dict
        The plan document (:func:`plan_document`).
    path : str or Path
        The JSON file.
    csv_path : str or Path, optional
        The measurements CSV (:func:`measurements_csv`); default: ``path``
        with the suffix ``.csv``.
    layout : {"rows", "columns"}
        The measurements as one object each (default) or as columns
        (:mod:`gearsight.io.plan_columns`); the CSV is the same.
    """
    from gearsight.io.output import atomic_write, to_json
    from gearsight.io.plan_columns import COLUMNS, LAYOUTS, compact, compact_json

    if layout not in LAYOUTS:
        raise ValueError(f"layout must be one of {LAYOUTS}, got {layout!r}")
    atomic_write(path, compact_json(compact(doc)) if layout == COLUMNS else to_json(doc))
    csv_file = Path(path).with_suffix(".csv") if csv_path is None else csv_path
    atomic_write(csv_file, measurements_csv_chunks(doc))  # streamed: rows never held whole
