"""The DMIS writer: a plan document to a part program (``docs/dmis.md``).

:func:`build_program` checks what a program must carry (unit vectors, head
records that agree with their A/B, labels of at most 16 characters) and
writes the header, the rotary-table and sensor definitions, the recall of the
calibrated sensors, the alignment passes, and one measurement block and one
``OUTPUT`` per point, with ``GOTO`` clearance moves around every setup and,
in a setup whose ``profile_moves`` is not ``"direct"``, around every profile.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gearsight import __version__
from gearsight.errors import InputError
from gearsight.io.dmis_results import ALIGNMENT_LABELS
from gearsight.metrology.alignment import ALIGNMENT_PASSES, choose_alignment
from gearsight.outputs.dmis.dialect import DEFAULT_DIALECT, Dialect, _rot
from gearsight.outputs.dmis.text import (
    ANGLE_DECIMALS,
    LABEL_MAX,
    LENGTH_DECIMALS,
    VECTOR_DECIMALS,
    _title,
    _vec,
    comment_lines,
    fmt,
    wrap_statement,
)
from gearsight.sight.dmis_path import APPROACH_MM, CLEARANCE_MM, RETRACT_MM, profile_runs

#: Most alignment passes a program may hold (each pass is about 20 statements).
MAX_ALIGNMENT_PASSES = 99
#: Labels of the alignment features and datums (``docs/dmis.md``, "Alignment").
FACE_LABEL, AXIS_LABEL = "REFFACE", "TABLEAXIS"
ALIGN_LABELS = ALIGNMENT_LABELS  # right-flank point, left-flank point, midpoint


@dataclass(frozen=True)
class ExportOptions:
    """Distances of the program's moves.

    Attributes
    ----------
    approach_mm : float
        ``SNSET/APPRCH``: distance along the PTMEAS vector from which each
        sample is approached (mm).
    retract_mm : float
        ``SNSET/RETRCT``: distance the sensor backs off after each sample (mm).
    clearance_mm : float
        Distance along the beam of the ``GOTO`` before the first and after the
        last point of every profile, and ``SNSET/CLRSRF`` (mm). The planner
        times its moves with the same distance (``gearsight plan --clearance``,
        10 mm by default).
    alignment_passes : int
        Passes of the alignment block that locates tooth 1
        (:mod:`gearsight.metrology.alignment`); 0 writes no alignment, and
        the program then assumes that the gear sits aligned on the table.
    """

    approach_mm: float = APPROACH_MM
    retract_mm: float = RETRACT_MM
    clearance_mm: float = CLEARANCE_MM
    alignment_passes: int = ALIGNMENT_PASSES

    def __post_init__(self):
        n = self.alignment_passes
        if isinstance(n, bool) or not isinstance(n, int) or not 0 <= n <= MAX_ALIGNMENT_PASSES:
            raise InputError(
                "--alignment-passes",
                f"must be an integer from 0 to {MAX_ALIGNMENT_PASSES}, got {n!r}",
            )
        for name in ("approach_mm", "retract_mm", "clearance_mm"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise InputError(f"--{name[:-3]}", f"must be a finite distance in mm, got {v!r}")
            if v < 0:
                raise InputError(f"--{name[:-3]}", f"must not be negative, got {v!r}")


@dataclass(frozen=True)
class _Head:
    index: int
    A: float | None  # deg
    B: float | None
    a: NDArray[np.float64]
    o: NDArray[np.float64]


def _int(v: Any, field: str, lo: int = 0) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or v < lo:
        raise InputError(field, f"must be an integer >= {lo}, got {v!r}")
    return v


def _positive(v: Any, field: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
        raise InputError(field, f"must be a positive number, got {v!r}")
    return float(v)


def _head_record(h: dict[str, Any], f: str) -> _Head:
    index = _int(h["index"], f"{f}.index")
    a = np.asarray(h["a"], dtype=float)
    o = np.asarray(h["o"], dtype=float)
    if abs(np.linalg.norm(a) - 1.0) > 1e-6:
        raise InputError(f"{f}.a", f"must be a unit vector, got {h['a']!r}")
    if abs(np.linalg.norm(o) - 1.0) > 1e-6 or abs(float(a @ o)) > 1e-6:
        raise InputError(f"{f}.o", "must be a unit vector normal to a")
    A, B = h["A_deg"], h["B_deg"]
    if (A is None) != (B is None):
        raise InputError(f"{f}.A_deg", "A_deg and B_deg must both be numbers or both be null")
    if A is not None:
        from gearsight.sight.head import index_positions_from_angles

        k = index_positions_from_angles([math.radians(A)], [math.radians(B)])
        if np.max(np.abs(k.a[0] - a)) > 1e-6:
            raise InputError(f"{f}.a", f"does not match A_deg = {A}, B_deg = {B}")
        return _Head(index, float(A), float(B), a, o)
    return _Head(index, None, None, a, o)


def point_label(tooth: int, flank: str, section: int, point: int) -> str:
    """The feature label of a point: ``T<tooth><R|L><section>P<point id>``, e.g. ``T9R4P5280``."""
    return f"T{tooth}{'R' if flank == 'right' else 'L'}{section}P{point}"


def plan_labels(doc: Mapping[str, Any]) -> list[str]:
    """The feature label of every measurement of a plan, in plan order.

    :func:`point_label`, with ``_2``, ``_3``, ... appended when a point is
    measured again.

    Raises
    ------
    InputError
        For ids that are not integers (tooth >= 1, point and section >= 0),
        or a label longer than 16 characters.
    """
    out: list[str] = []
    count: dict[str, int] = {}
    for k, s in enumerate(doc["setups"]):
        for j, m in enumerate(s["measurements"]):
            fm = f"setups[{k}].measurements[{j}]"
            point = _int(m["point"], f"{fm}.point")
            tooth = _int(m["tooth"], f"{fm}.tooth", 1)
            section = _int(m["section"], f"{fm}.section")
            label = point_label(tooth, m["flank"], section, point)
            n = count.get(label, 0) + 1
            count[label] = n
            if n > 1:
                label = f"{label}_{n}"
            if len(label) > LABEL_MAX:
                raise InputError(f"{fm}.point", f"label {label} is longer than {LABEL_MAX}")
            out.append(label)
    return out


def sensor_label(index: int) -> str:
    """The sensor label of a head index position: ``PLT<index>``."""
    return f"PLT{index}"


def plan_digest(doc: Mapping[str, Any]) -> str:
    """First 16 hex digits of the SHA-256 of the plan document (canonical JSON)."""
    text = json.dumps(doc, sort_keys=True, ensure_ascii=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class DmisProgram:
    """A DMIS program and what it holds.

    Attributes
    ----------
    text : str
        The program: ASCII, one newline character at the end of every line.
    measurements : int
        Measurement blocks (one per measured point).
    sensors : int
        Sensor definitions (head index positions used).
    sensor_changes : int
        Sensor selections.
    table_moves : int
        Table moves.
    unreachable : int
        Points of the plan that it could not measure (listed as comments).
    """

    text: str
    measurements: int
    sensors: int
    sensor_changes: int
    table_moves: int
    unreachable: int

    @property
    def lines(self) -> int:
        """Physical lines."""
        return self.text.count("\n")

    @property
    def size(self) -> int:
        """Bytes (ASCII)."""
        return len(self.text.encode("ascii"))


class _Out:
    """Statement sink: renders, checks length, wraps."""

    def __init__(self, dialect: Dialect):
        self.d = dialect
        self.lines: list[str] = []

    def stmt(self, kind: str, **fields: str) -> None:
        self.lines.extend(wrap_statement(self.d.render(kind, **fields)))

    def comment(self, text: str) -> None:
        self.lines.extend(comment_lines(text))


def _scan_groups(meas: list[dict[str, Any]]) -> list[list[int]]:
    """Runs of consecutive measurements on one profile (tooth, flank, section).

    The same runs that ``gearsight verify`` and the planner check the path of
    (:func:`gearsight.sight.dmis_path.profile_runs`).
    """
    return profile_runs([(m["tooth"], m["flank"], m["section"]) for m in meas])


def build_program(
    doc: Mapping[str, Any],
    dialect: Dialect = DEFAULT_DIALECT,
    options: ExportOptions | None = None,
) -> DmisProgram:
    """The DMIS program of a plan document.

    Parameters
    ----------
    doc : mapping
        A plan document validated by :func:`gearsight.io.plan_in.parse_plan`
        (``docs/formats.md``): lengths in mm, angles in rad, positions and
        normals in the gear frame at omega = 0.
    dialect : Dialect
        Statement forms and conventions.
    options : ExportOptions, optional
        Approach, retract and clearance distances (mm).

    Returns
    -------
    DmisProgram

    Raises
    ------
    InputError
        When the plan holds values that a program cannot carry: a head record
        whose a is not a unit vector or does not match its A/B, two different
        records for one index number, non-integer ids, a missing probe
        standoff, or a label longer than 16 characters.
    """
    opts = options or ExportOptions()
    d = dialect
    probe = doc.get("probe")
    params = probe.get("parameters") if isinstance(probe, dict) else None
    if not isinstance(params, dict):
        raise InputError("probe.parameters", "is required to define the sensor")
    standoff = _positive(params.get("standoff_mm"), "probe.parameters.standoff_mm")
    mrange = _positive(params.get("measuring_range_mm"), "probe.parameters.measuring_range_mm")

    heads: dict[int, _Head] = {}
    order: list[int] = []
    labels = iter(plan_labels(doc))
    prepared = []
    for k, s in enumerate(doc["setups"]):
        f = f"setups[{k}]"
        h = _head_record(s["head"], f"{f}.head")
        old = heads.get(h.index)
        if old is None:
            heads[h.index] = h
            order.append(h.index)
        elif (
            old.A != h.A
            or old.B != h.B
            or np.max(np.abs(old.a - h.a)) > 1e-9
            or np.max(np.abs(old.o - h.o)) > 1e-9
        ):
            raise InputError(f"{f}.head", f"index {h.index} differs from its earlier record")
        rows = []
        for j, m in enumerate(s["measurements"]):
            fm = f"{f}.measurements[{j}]"
            label = next(labels)
            normal = np.asarray(m["normal"], dtype=float)
            if abs(np.linalg.norm(normal) - 1.0) > 1e-6:
                raise InputError(f"{fm}.normal", "must be a unit vector")
            omega = float(m["table_angle"] if s["kind"] == "rotary_scan" else s["table_angle"])
            rows.append((label, np.asarray(m["position"], dtype=float), normal, omega))
        prepared.append((k, s, h, rows))
    if order and max(len(sensor_label(i)) for i in order) > LABEL_MAX:
        raise InputError("setups", f"a head index number makes a sensor label over {LABEL_MAX}")

    out = _Out(d)
    gear = doc.get("gear") if isinstance(doc.get("gear"), dict) else {}
    gear_name = str(gear.get("name") or gear.get("file") or "gear")
    unreachable = doc.get("unreachable") or []
    n_points = sum(len(r) for *_, r in prepared)
    n_rot = sum(1 for _, s, _, _ in prepared if s["kind"] == "rotary_scan")

    out.stmt("header", title=_title(f"gearsight: {gear_name}"), version=d.version)
    out.comment(f"written by gearsight {__version__} from a plan file; see docs/dmis.md")
    out.comment(f"dialect {d.name}: {d.description}")
    out.comment(
        f"gear: {gear_name}; probe: {probe.get('name', '')}; "
        f"head: {(doc.get('head') or {}).get('name', '')}"
    )
    out.comment(
        f"plan: method {doc.get('method', '?')}, {len(prepared)} setups "
        f"({n_rot} synchronised rotary scans), {n_points} points, digest {plan_digest(doc)}"
    )
    sense = "counter-clockwise" if d.table_sign == 1 else "clockwise"
    frame = (
        "the gear (part) frame at table angle 0; the controller turns them with the table"
        if d.coordinates == "part"
        else "the machine frame at the commanded table angle"
    )
    out.comment(f"units mm and degrees. Points, normals and moves are in {frame}.")
    out.comment(
        f"table angle = {'+' if d.table_sign == 1 else '-'}omega in degrees: positive "
        f"{sense} seen from +z (gearsight's omega is counter-clockwise positive)."
    )
    out.comment(
        "PTMEAS vector: from the point towards the sensor (-a, a = beam direction). "
        "GOTO: the sensor's measuring point, one standoff along the beam from the laser."
    )
    if unreachable:
        out.comment(
            f"{_count(len(unreachable), 'point')} of the plan unreachable, not measured (ids):"
        )
        out.comment(
            " ".join(f"{u.get('point')}" if isinstance(u, dict) else "?" for u in unreachable)
        )
    out.stmt("units")
    out.stmt("mode")

    out.comment("rotary table: axis through the part origin along +z")
    tl = d.table_label
    out.stmt("table_def", label=tl, x="0.0", y="0.0", z="0.0", i="0.0", j="0.0", k="1.0")

    out.comment(f"sensors: PLT probe, standoff {fmt(standoff, 6)} mm, range {fmt(mrange, 6)} mm")
    for i in order:
        h = heads[i]
        fields = _sensor_fields(h, standoff, mrange)
        if h.A is not None:
            out.comment(
                f"{sensor_label(i)}: index {i}, A {fmt(h.A, ANGLE_DECIMALS)} B "
                f"{fmt(h.B, ANGLE_DECIMALS)} deg; a ({', '.join(fields['a'])}), "
                f"o ({', '.join(fields['o'])})"
            )
            out.stmt(
                "sensor_ab",
                A=fmt(h.A, ANGLE_DECIMALS),
                B=fmt(d.head_b(h.B), ANGLE_DECIMALS),
                **fields["f"],
            )
        else:
            out.comment(f"{sensor_label(i)}: index {i}, explicit a and o (machine frame)")
            out.stmt("sensor_vec", **fields["f"])

    out.comment(
        "calibration: every sensor is calibrated (CALIB/SENS on the reference sphere) "
        "before this program runs and its result saved as SA(label); the program recalls "
        "and selects only calibrated sensors"
    )
    for i in order:
        out.stmt("recall_sensor", label=sensor_label(i))

    cur_sensor: int | None = None
    cur_angle: str | None = None
    n_changes = n_moves = n_meas = 0
    L, V = LENGTH_DECIMALS, VECTOR_DECIMALS

    def from_part(v: NDArray[np.float64], omega: float) -> NDArray[np.float64]:
        """A gear-frame (omega = 0) vector in the output coordinates at table angle omega."""
        return v if d.coordinates == "part" else _rot(v, omega)

    def from_machine(v: NDArray[np.float64], omega: float) -> NDArray[np.float64]:
        """A machine-frame vector in the output coordinates at table angle omega."""
        return _rot(v, -omega) if d.coordinates == "part" else v

    def select(h: _Head) -> None:
        nonlocal cur_sensor, n_changes
        if h.index != cur_sensor:
            out.stmt("select", label=sensor_label(h.index))
            out.stmt("approach", dist=fmt(opts.approach_mm, 6))
            out.stmt("retract", dist=fmt(opts.retract_mm, 6))
            out.stmt("clearance", dist=fmt(opts.clearance_mm, 6))
            cur_sensor = h.index
            n_changes += 1

    def table(omega: float) -> None:
        nonlocal cur_angle, n_moves
        text = d.table_angle_text(omega)
        if text != cur_angle:
            out.stmt("table_move", label=tl, angle=text)
            cur_angle = text
            n_moves += 1

    last_goto: list[NDArray[np.float64]] = []

    def goto(p: NDArray[np.float64], a_out: NDArray[np.float64], omega: float, up=0.0) -> None:
        q = from_part(p, omega) - opts.clearance_mm * a_out + np.array([0.0, 0.0, up])
        x, y, z = _vec(q, L)
        out.stmt("goto", x=x, y=y, z=z)
        last_goto[:] = [q]

    def lift(h: float) -> None:
        """Straight up by h from the last GOTO: the route via a safe height (``lift_mm``)."""
        x, y, z = _vec(last_goto[0] + np.array([0.0, 0.0, h]), L)
        out.stmt("goto", x=x, y=y, z=z)

    def feature(label: str, p: NDArray[np.float64], n: NDArray[np.float64], omega: float) -> None:
        x, y, z = _vec(from_part(p, omega), L)
        i_, j_, k_ = _vec(from_part(n, omega), V)
        out.stmt("feature", label=label, x=x, y=y, z=z, i=i_, j=j_, k=k_)

    def measure(label: str, p: NDArray[np.float64], h: _Head, omega: float) -> None:
        out.stmt("meas", label=label)
        x, y, z = _vec(from_part(p, omega), L)
        vi, vj, vk = _vec(-from_machine(h.a, omega), V)
        out.stmt("ptmeas", x=x, y=y, z=z, i=vi, j=vj, k=vk)
        out.stmt("endmes")

    if opts.alignment_passes:
        try:
            choice = choose_alignment(doc)
        except InputError as e:
            raise InputError(
                e.field, f"{e.reason}; or write the program without alignment "
                "(--alignment-passes 0)"
            ) from None  # fmt: skip
        lo, hi = choice.space
        what = (
            f"the tooth space between tooth {lo} and tooth {hi}"
            if lo != hi
            else f"the two flanks of tooth {lo}"
        )
        out.comment(
            "alignment 1: the table axis and the gear's reference face, from the calibrated "
            "rotary table (the gear is clamped on the table axis, its face on the table top)"
        )
        zero, up = ("0.0", "0.0", "0.0"), ("0.0", "0.0", "1.0")
        out.stmt("face_def", label=FACE_LABEL, **dict(zip("xyzijk", zero + up, strict=True)))
        out.stmt("axis_def", label=AXIS_LABEL, **dict(zip("xyzijk", zero + up, strict=True)))
        out.stmt("datum_nominal", label=FACE_LABEL, datum="A")
        out.stmt("datum_nominal", label=AXIS_LABEL, datum="B")
        mid_deg = math.degrees(choice.midpoint_angle)
        out.comment(
            f"alignment 2: tooth 1 from {what} (right flank, then left), "
            f"{opts.alignment_passes} pass(es): each pass sets x towards the measured "
            f"midpoint and turns the frame by {fmt(-mid_deg, ANGLE_DECIMALS)} deg, the "
            "nominal midpoint's polar angle reversed"
        )
        al_rows = []
        for (k, j), label in zip(choice.rows, ALIGN_LABELS, strict=False):
            _, _, h, rows = prepared[k]
            _, p, n, omega = rows[j]
            feature(label, p, n, omega)
            al_rows.append((label, p, h, omega))
        mid = choice.nominal.mean(axis=0)
        radial = np.array([mid[0], mid[1], 0.0]) / math.hypot(mid[0], mid[1])
        feature(ALIGN_LABELS[2], mid, radial, 0.0)
        for pas in range(1, opts.alignment_passes + 1):
            out.comment(f"alignment pass {pas} of {opts.alignment_passes}")
            for label, p, h, omega in al_rows:
                select(h)
                table(omega)
                a_out = from_machine(h.a, omega)
                goto(p, a_out, omega)
                measure(label, p, h, omega)
                goto(p, a_out, omega)
            out.stmt("const_mid", label=ALIGN_LABELS[2], first=ALIGN_LABELS[0],
                     second=ALIGN_LABELS[1])  # fmt: skip
            out.stmt("datum_actual", label=ALIGN_LABELS[2], datum="C")
            out.stmt("datum_set", label=f"ALIGN{pas}", primary="A", secondary="B",
                     tertiary="C")  # fmt: skip
            out.stmt("datum_rotate", label=f"GEAR{pas}", angle=fmt(-mid_deg, ANGLE_DECIMALS))
        for label in ALIGN_LABELS:
            out.stmt("output", label=label)
    else:
        out.comment(
            "no alignment (alignment passes 0): the gear must sit aligned on the table, "
            "tooth 1 where the plan expects it"
        )

    for k, s, h, rows in prepared:
        kind = "synchronised rotary scan" if s["kind"] == "rotary_scan" else "fixed table"
        angles = sorted({d.table_angle_text(r[3]) for r in rows}, key=float)
        span = angles[0] if len(angles) == 1 else f"{angles[0]} .. {angles[-1]}"
        out.comment(
            f"setup {k} ({kind}): {sensor_label(h.index)}, table {span} deg, "
            f"{_count(len(s['scans']), 'profile')}, {_count(len(rows), 'point')}"
        )
        h_lift = float(s.get("lift_mm", 0.0) or 0.0)
        if h_lift > 0 and last_goto:
            out.comment(f"via a safe height {fmt(h_lift, 6)} mm above the GOTO points")
            lift(h_lift)
        else:
            h_lift = 0.0
        select(h)
        groups = _scan_groups(s["measurements"])
        direct = s["kind"] == "fixed" and s.get("profile_moves") == "direct"
        for g, group in enumerate(groups):
            m0 = s["measurements"][group[0]]
            out.comment(
                f"tooth {m0['tooth']}, {m0['flank']} flank, section {m0['section']} "
                f"(z {fmt(m0['z'], 6)} mm): {_count(len(group), 'point')}"
            )
            first = rows[group[0]]
            table(first[3])
            if g == 0 and h_lift > 0:  # across above the GOTO, then down to it
                goto(first[1], from_machine(h.a, first[3]), first[3], h_lift)
            if g == 0 or not direct:
                goto(first[1], from_machine(h.a, first[3]), first[3])
            for j in group:
                label, p, n, omega = rows[j]
                table(omega)
                feature(label, p, n, omega)
                measure(label, p, h, omega)
                out.stmt("output", label=label)
                n_meas += 1
            last = rows[group[-1]]
            if g == len(groups) - 1 or not direct:
                goto(last[1], from_machine(h.a, last[3]), last[3])
    out.stmt("end")
    text = "\n".join(out.lines) + "\n"
    return DmisProgram(text, n_meas, len(order), n_changes, n_moves, len(unreachable))


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}" if n == 1 else f"{n} {noun}s"


def _sensor_fields(h: _Head, standoff: float, mrange: float) -> dict[str, Any]:
    V = VECTOR_DECIMALS
    a, n, o = _vec(h.a, V), _vec(-h.a, V), _vec(h.o, V)
    f = {
        "label": sensor_label(h.index),
        "ai": a[0], "aj": a[1], "ak": a[2],
        "ni": n[0], "nj": n[1], "nk": n[2],
        "oi": o[0], "oj": o[1], "ok": o[2],
        "standoff": fmt(standoff, 6),
        "range": fmt(mrange, 6),
    }  # fmt: skip
    return {"f": f, "a": a, "o": o}
