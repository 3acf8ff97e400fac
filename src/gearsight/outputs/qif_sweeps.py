"""QIF 3.0 measurement plans of line-scan (sweep) plans (``docs/qif.md``, "Line-scan plans").

:func:`qif_sweep_plan` writes a checked line-scan plan document
(:mod:`gearsight.io.sweep_plan_in`) as a QIF document with the measurement
resources (the CMM with its rotary table; the line scanner and the head as
user-defined attributes of the CMM, as for the point laser in
:mod:`gearsight.outputs.qif`), one point-defined surface feature per swept
flank (its evaluation area: the four corners of L_alpha x L_beta and its
middle on the ideal flank, with their outward normals, gear frame at omega 0),
and the plan: one step per sweep, in order, whose attributes hold the sweep
(head index, a and o, lines, z range, table angles at the first and last
line, speed, emitter at the first line, time). Results of a line scan are
written by :func:`gearsight.outputs.qif.qif_results`, as for point data.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from gearsight.geometry.flank import flank_surface
from gearsight.outputs.qif import LENGTH_DECIMALS, VECTOR_DECIMALS, _Doc, _vec


def flank_label(tooth: int, flank: str) -> str:
    """Name of a swept flank's feature: ``T<tooth><R|L>``."""
    return f"T{tooth}{'R' if flank == 'right' else 'L'}"


def qif_sweep_plan(doc: Mapping[str, Any], sensor, gear) -> str:
    """The QIF plan document of a checked line-scan plan (XML text).

    Parameters
    ----------
    doc : mapping
        Checked by :func:`gearsight.io.sweep_plan_in.parse_sweep_plan`.
    sensor : LineSensor
        The plan's line scanner.
    gear : Gear
        The plan's gear (the features' defining points lie on its flanks).
    """
    from gearsight.io.sweep_plan_in import sweeps_of
    from gearsight.planning.sweeps import line_poses

    digest = hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()
    d = _Doc("sweepplan:" + digest)
    d.file_units()
    sweeps = sweeps_of(dict(doc))
    used = sorted({s.index for s in sweeps})
    res = d.sub(d.root, "MeasurementResources")
    devices = d.sub(res, "MeasurementDevices", n="1")
    cmm_id = d.new_id()
    cmm = d.sub(devices, "CartesianCMM", id=cmm_id)
    d.sub(cmm, "Name", "CMM")
    d.sub(
        cmm,
        "Description",
        "Cartesian CMM with a rotary table and an indexable head carrying a laser line "
        "scanner (the attributes laser_line_scanner.* and indexable_head.*; docs/qif.md)",
    )
    d.attributes(
        cmm,
        [
            ("Str", "laser_line_scanner.Name", str(doc["probe"])),
            ("D1", "laser_line_scanner.standoff_mm", sensor.standoff),
            ("D1", "laser_line_scanner.depth_of_field_mm", sensor.depth_of_field),
            ("D1", "laser_line_scanner.fan_angle_deg", math.degrees(sensor.fan_angle)),
            ("I1", "laser_line_scanner.points_per_line", int(sensor.points_per_line)),
            ("D1", "laser_line_scanner.line_rate_hz", sensor.line_rate),
            ("D1", "laser_line_scanner.triangulation_angle_deg",
             math.degrees(sensor.probe.triangulation_angle)),
            ("Str", "indexable_head.Name", str(doc.get("head", ""))),
            ("D1", "indexable_head.mount_roll_deg", float(doc.get("mount_roll_deg", 0.0))),
            ("Str", "indexable_head.index_positions_used", " ".join(str(i) for i in used)),
        ],
    )  # fmt: skip
    table = d.sub(cmm, "RotaryTable")
    d.sub(table, "LocationOnCMM", "0.0 0.0 0.0")
    d.sub(table, "AxisDirection", "0.0 0.0 1.0")
    d.sub(table, "ZeroIndexDirection", "1.0 0.0 0.0")
    d.linear(table, "TableRadius", 0.5 * gear.tip_diameter)
    errors = d.sub(table, "TableErrors")
    for tag in ("AxialError", "RadialError", "TangentialError"):
        d.linear(errors, tag, 0.0)

    (l0, l1), (z0, z1) = doc["area"]["roll_length_mm"], doc["area"]["z_mm"]
    rb = gear.base_radius
    corners = [(z0, l0), (z0, l1), (z1, l1), (z1, l0), (0.5 * (z0 + z1), 0.5 * (l0 + l1))]
    flanks = list(dict.fromkeys((s.tooth, s.flank) for s in sweeps))
    feats = d.sub(d.root, "Features")
    defs = d.sub(feats, "FeatureDefinitions", n="1")
    def_id = d.new_id()
    d.sub(defs, "PointDefinedSurfaceFeatureDefinition", id=def_id)
    noms = d.sub(feats, "FeatureNominals", n=str(len(flanks)))
    nominal_ids = {}
    for t, f in flanks:
        name = flank_label(t, "right" if f > 0 else "left")
        nid = d.new_id()
        e = d.sub(noms, "PointDefinedSurfaceFeatureNominal", id=nid)
        d.sub(e, "Name", name)
        d.sub(e, "FeatureDefinitionId", def_id)
        pts = d.sub(e, "DefiningPoints", n=str(len(corners)))
        for k, (z, L) in enumerate(corners, start=1):
            fs = flank_surface(gear, t, f, np.array([z]), np.array([L / rb]))
            dp = d.sub(pts, "DefiningPoint", id=d.new_id())
            d.sub(dp, "Point", _vec(fs.position[0], LENGTH_DECIMALS))
            d.sub(dp, "Normal", _vec(fs.normal[0], VECTOR_DECIMALS))
            d.sub(dp, "SequenceNumber", str(k))
        nominal_ids[(t, f)] = (nid, name)
    items = d.sub(feats, "FeatureItems", n=str(len(flanks)))
    item_ids = {}
    for key, (nid, name) in nominal_ids.items():
        iid = d.new_id()
        e = d.sub(items, "PointDefinedSurfaceFeatureItem", id=iid)
        d.sub(e, "FeatureNominalId", nid)
        d.sub(e, "FeatureName", name)
        d.sub(d.sub(e, "DeterminationMode"), "Checked")
        item_ids[key] = iid

    plan = d.sub(d.root, "Plan")
    root = d.sub(plan, "OrderedPlanRoot")
    steps = d.sub(root, "Steps", n=str(len(sweeps)))
    for k, s in enumerate(sweeps):
        omega, _, e_m = line_poses(gear, s)
        el = d.sub(steps, "NumberedPlanElement")
        d.sub(el, "SequenceNumber", str(k + 1))
        action = d.sub(el, "MeasureSpecifiedFeatures")
        d.attributes(
            action,
            [
                ("I1", "sweep", k + 1),
                ("I1", "tooth", s.tooth),
                ("Str", "flank", "right" if s.flank > 0 else "left"),
                ("I1", "head_index", s.index),
                ("Str", "probe_direction_a", _vec(s.a, VECTOR_DECIMALS)),
                ("Str", "orientation_o", _vec(s.o, VECTOR_DECIMALS)),
                ("I1", "lines", s.lines),
                ("D1", "z_start_mm", s.z_start),
                ("D1", "z_end_mm", s.z_end),
                ("D1", "table_angle_start_deg", math.degrees(float(omega[0]))),
                ("D1", "table_angle_end_deg", math.degrees(float(omega[-1]))),
                ("D1", "speed_mm_s", s.speed),
                ("Str", "emitter_start_mm", _vec(e_m[0], LENGTH_DECIMALS)),
                ("D1", "time_s", s.time),
            ],
        )
        d.ids(action, "PreferredResourceIds", [cmm_id])
        d.ids(action, "FeatureItemIds", [item_ids[(s.tooth, s.flank)]])
    return d.text()
