"""DMIS programs for line-scanner sweep plans: writer, checker and reader (``docs/dmis.md``).

A line-scan plan (:mod:`gearsight.jobs.sweep_plan`) is a list of helix
sweeps: at one head index position the CMM moves the sensor straight along
z while the rotary table turns with the helix (``docs/line-scanner.md``,
section 3). DMIS 5 has sensor definitions, scanning mode and path
measurement (``SCNMOD``, ``P(label)=PATH/...``, ``PAMEAS``), but no standard
statement that couples a CMM path with a rotary-table motion, and none that
describes a laser line. :data:`SWEEP_STATEMENTS` therefore adds to the
point program's forms (:data:`gearsight.outputs.dmis.STATEMENTS`) the forms
of one sweep, each marked public or assumed:

``F(label)=FEAT/GSURF`` (the flank, assumed), ``P(label)=PATH/LINE,...``
(the straight CMM path of the measuring point in the CMM's frame, assumed;
``PATH/ARC`` is public), ``FEDRAT/SCNVEL,MMPS,v`` (the sweep speed,
assumed), ``MEAS/GSURF,F(label),lines`` (public keyword), and
``PAMEAS/P(label),RT(table),angle`` (the path measured while the table
turns to ``angle`` in step with it; ``PAMEAS/P(label)`` is public, the table
coupling assumed).

Frames: the ``GOTO`` moves are in the part frame at the commanded table
angle, as in point programs; the ``PATH`` is in the CMM's frame (the part
frame with the table at 0), where the sweep's CMM motion is a straight line.
Lengths mm, angles deg in the program; rad inside.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gearsight import __version__
from gearsight.errors import InputError
from gearsight.geometry.frames import rotate_z
from gearsight.outputs.dmis.dialect import (
    DEFAULT_DIALECT,
    STATEMENTS,
    Dialect,
    Form,
    _major_word,
    _template_regex,
)
from gearsight.outputs.dmis.ledger import ProgramLedger
from gearsight.outputs.dmis.text import (
    COMMENT,
    LABEL_MAX,
    LENGTH_DECIMALS,
    VECTOR_DECIMALS,
    _title,
    _vec,
    comment_lines,
    fmt,
    statements,
    wrap_statement,
)
from gearsight.sight.dmis_path import APPROACH_MM, CLEARANCE_MM, RETRACT_MM

#: Kinds of the point program used unchanged in a sweep program.
_SHARED = (
    "header", "units", "mode", "approach", "retract", "clearance", "table_def",
    "sensor_vec", "recall_sensor", "select", "table_move", "goto", "endmes", "output", "end",
)  # fmt: skip

#: The statement table of a sweep program: the shared point-program forms plus the sweep's.
SWEEP_STATEMENTS: dict[str, Form] = {
    **{k: STATEMENTS[k] for k in _SHARED},
    "scan_on": Form("SCNMOD/ON", "public", "scanning mode on"),
    "scan_off": Form("SCNMOD/OFF", "public", "scanning mode off"),
    "sweep_feature": Form(
        "F({label})=FEAT/GSURF",
        "assumed",
        "the swept flank as a general surface, no CAD reference (gearsight evaluates it)",
    ),
    "sweep_path": Form(
        "P({label})=PATH/LINE,CART,{x0},{y0},{z0},{x1},{y1},{z1},{i},{j},{k}",
        "assumed",
        "the straight path of the measuring point from the first to the last line, "
        "in the CMM's frame (the part frame with the table at 0), and the vector from "
        "the flank to the sensor (-a); modelled on the public PATH/ARC form",
    ),
    "sweep_speed": Form(
        "FEDRAT/SCNVEL,MMPS,{speed}",
        "assumed",
        "the sweep's CMM speed (mm/s), set by the line spacing x line rate; modelled on "
        "the public ACLRAT/SCNACL form",
    ),
    "sweep_meas": Form(
        "MEAS/GSURF,F({label}),{lines}", "public", "measure the surface: lines of the sweep"
    ),
    "sweep_pameas": Form(
        "PAMEAS/P({label}),RT({table}),{angle}",
        "assumed",
        "measure along the path while the table turns from its angle at the start to "
        "angle (deg) in step with the CMM (synchronised helix motion); PAMEAS/P(label) is public",
    ),
}


@dataclass(frozen=True)
class _Matcher:
    regex: Mapping[str, re.Pattern[str]]
    by_major: Mapping[str, tuple[str, ...]]

    def match(self, st: str) -> tuple[str, dict[str, str]] | None:
        for kind in self.by_major.get(_major_word(st) or "", ()):
            m = self.regex[kind].match(st)
            if m:
                return kind, m.groupdict()
        return None


def _matcher(forms: Mapping[str, Form]) -> _Matcher:
    regex, by_major = {}, {}
    for kind, form in forms.items():
        regex[kind] = _template_regex(form.template)
        major = _major_word(form.template.replace("{label}", "L"))
        by_major.setdefault(major, []).append(kind)
    return _Matcher(regex, {k: tuple(v) for k, v in by_major.items()})


_MATCH = _matcher(SWEEP_STATEMENTS)


@dataclass(frozen=True)
class SweepExportOptions:
    """Distances of a sweep program's moves (mm); as :class:`ExportOptions`."""

    approach_mm: float = APPROACH_MM
    retract_mm: float = RETRACT_MM
    clearance_mm: float = CLEARANCE_MM


@dataclass(frozen=True)
class SweepProgram:
    """A sweep program and its counts."""

    text: str
    lines: int
    size: int
    sweeps: int
    sensors: int
    table_moves: int


def assumed_forms() -> list[str]:
    """The assumed forms of :data:`SWEEP_STATEMENTS`, fields shown as ``...`` (for the header)."""
    out = []
    for form in SWEEP_STATEMENTS.values():
        if form.source == "assumed":
            t = re.sub(r"\{[a-z0-9]+\}(,\{[a-z0-9]+\})*", "...", form.template)
            out.append(t)
    return list(dict.fromkeys(out))


def sweep_label(n: int) -> str:
    """Label of sweep n (1-based): ``SW<n>``."""
    return f"SW{n}"


def scanner_label(index: int) -> str:
    """Label of the line scanner at a head index position: ``LS<index>``."""
    return f"LS{index}"


def _render(kind: str, **f: Any) -> str:
    return SWEEP_STATEMENTS[kind].template.format(**f)


def build_sweep_program(
    doc: Mapping[str, Any],
    sensor,
    dialect: Dialect = DEFAULT_DIALECT,
    options: SweepExportOptions | None = None,
    gear=None,
) -> SweepProgram:
    """The DMIS program of a checked line-scan plan document.

    Parameters
    ----------
    doc : mapping
        Checked by :func:`gearsight.io.sweep_plan_in.parse_sweep_plan`.
    sensor : LineSensor
        The plan's line scanner (standoff, depth of field, fan, points, rate).
    dialect : Dialect
        Table-angle conventions (sign, range); its ``coordinates`` must be ``"part"``.
    options : SweepExportOptions, optional
    gear : Gear
        The plan's gear (its twist rate sets the table's end angle).

    Raises
    ------
    InputError
        ``--dialect`` for a machine-coordinate dialect; ``sweeps`` for a label too long.
    """
    from gearsight.io.sweep_plan_in import sweeps_of
    from gearsight.planning.sweeps import line_poses

    if dialect.coordinates != "part":
        raise InputError("--dialect", "a sweep program is written in part coordinates only")
    opts = options or SweepExportOptions()
    sweeps = sweeps_of(dict(doc))
    so, dof = sensor.standoff, sensor.depth_of_field
    lines: list[str] = []

    def stmt(kind: str, **f: Any) -> None:
        lines.extend(wrap_statement(_render(kind, **f)))

    def comment(text: str) -> None:
        lines.extend(comment_lines(text))

    def L(v):  # lengths
        return _vec(v, LENGTH_DECIMALS)

    indices = list(dict.fromkeys(s.index for s in sweeps))
    if indices and max(len(scanner_label(i)) for i in indices) > LABEL_MAX:
        raise InputError("sweeps", f"a head index number makes a sensor label over {LABEL_MAX}")
    stmt(
        "header", title=_title(f"gearsight line scan: {doc['gear_file']}"), version=dialect.version
    )
    comment(f"written by gearsight {__version__} from a line-scan plan file; see docs/dmis.md")
    comment(
        "sweep program; assumed forms, not confirmed on a controller (docs/dmis.md): "
        + "; ".join(assumed_forms())
    )
    comment(
        f"probe {doc['probe']}: line scanner, standoff {fmt(so, 6)} mm, depth of field "
        f"{fmt(dof, 6)} mm, fan {fmt(math.degrees(sensor.fan_angle), 6)} deg, "
        f"{sensor.points_per_line} points per line, {fmt(sensor.line_rate, 6)} lines/s; "
        "the fan, points and line rate belong to the sensor's calibration (RECALL/SA)"
    )
    comment(
        f"head {doc.get('head', '')}, mount roll {fmt(float(doc.get('mount_roll_deg', 0.0)), 6)} "
        f"deg; scene {doc['scene']}; {len(sweeps)} sweeps, "
        f"{sum(s.lines for s in sweeps)} lines, planned {fmt(doc['totals']['time_s'], 3)} s"
        if "totals" in doc
        else f"{len(sweeps)} sweeps"
    )
    sense = "counter-clockwise" if dialect.table_sign == 1 else "clockwise"
    comment(
        "units mm and deg; GOTO in the part frame at the commanded table angle; PATH in "
        "the CMM's frame (part frame with the table at 0); vectors from the flank to the "
        f"sensor (-a); table angles {sense} positive seen from +z, range {dialect.table_range}"
    )
    comment(
        "no alignment block: the gear must sit on the table as the plan expects (tooth 1 "
        "at its nominal angle), or be aligned by a point program first"
    )
    stmt("units")
    stmt("mode")
    table = dialect.table_label
    stmt("table_def", label=table, x="0.0", y="0.0", z="0.0", i="0.0", j="0.0", k="1.0")
    for i in indices:
        s = next(s for s in sweeps if s.index == i)
        a, o = np.asarray(s.a), np.asarray(s.o)
        comment(f"{scanner_label(i)}: index {i}; a ({', '.join(_vec(a, 6))}), o "
                f"({', '.join(_vec(o, 6))}) in the machine frame")  # fmt: skip
        n = _vec(-a, VECTOR_DECIMALS)
        oo = _vec(o, VECTOR_DECIMALS)
        stmt("sensor_vec", label=scanner_label(i), ai=n[0], aj=n[1], ak=n[2], ni=n[0], nj=n[1],
             nk=n[2], oi=oo[0], oj=oo[1], ok=oo[2], standoff=fmt(so, LENGTH_DECIMALS),
             range=fmt(dof, LENGTH_DECIMALS))  # fmt: skip
    for i in indices:
        stmt("recall_sensor", label=scanner_label(i))
    stmt("scan_on")
    current = None
    moves = 0
    last_angle = None
    for n_sw, s in enumerate(sweeps, start=1):
        lab = sweep_label(n_sw)
        if len(lab) > LABEL_MAX:
            raise InputError("sweeps", f"sweep label {lab} is over {LABEL_MAX} characters")
        omega, z, e_m = line_poses(gear, s)
        a = np.asarray(s.a)
        m0, m1 = e_m[0] + so * a, e_m[-1] + so * a  # measuring points, machine frame
        w0, w1 = float(omega[0]), float(omega[-1])
        if abs(w1 - w0) >= math.pi:
            raise InputError(f"sweeps[{n_sw - 1}]", "the table turns half a turn or more")
        step = abs(s.z_end - s.z_start) / (s.lines - 1)
        comment(
            f"sweep {n_sw} of {len(sweeps)}: tooth {s.tooth} {'right' if s.flank > 0 else 'left'}"
            f" flank, {scanner_label(s.index)}; {s.lines} lines {fmt(step, 6)} mm apart, z "
            f"{fmt(s.z_start, 4)} -> {fmt(s.z_end, 4)} mm at {fmt(s.speed, 6)} mm/s; table "
            f"{fmt(math.degrees(w0), 6)} -> {fmt(math.degrees(w1), 6)} deg with the CMM"
        )
        if s.index != current:
            stmt("select", label=scanner_label(s.index))
            stmt("approach", dist=fmt(opts.approach_mm, LENGTH_DECIMALS))
            stmt("retract", dist=fmt(opts.retract_mm, LENGTH_DECIMALS))
            stmt("clearance", dist=fmt(opts.clearance_mm, LENGTH_DECIMALS))
            current = s.index
        stmt("sweep_feature", label=lab)
        v = _vec(-a, VECTOR_DECIMALS)
        p0, p1 = L(m0), L(m1)
        stmt("sweep_path", label=lab, x0=p0[0], y0=p0[1], z0=p0[2], x1=p1[0], y1=p1[1],
             z1=p1[2], i=v[0], j=v[1], k=v[2])  # fmt: skip
        stmt("sweep_speed", speed=fmt(s.speed, LENGTH_DECIMALS))
        angle0 = dialect.table_angle_text(w0)
        if angle0 != last_angle:
            stmt("table_move", label=table, angle=angle0)
            moves += 1
        c0 = rotate_z(m0 - opts.clearance_mm * a, -w0)
        g0 = rotate_z(m0, -w0)
        for q in (c0, g0):
            x = L(q)
            stmt("goto", x=x[0], y=x[1], z=x[2])
        stmt("sweep_meas", label=lab, lines=str(s.lines))
        angle1 = dialect.table_angle_text(w1)
        stmt("sweep_pameas", label=lab, table=table, angle=angle1)
        stmt("endmes")
        moves += 1
        last_angle = angle1
        x = L(rotate_z(m1 - opts.clearance_mm * a, -w1))
        stmt("goto", x=x[0], y=x[1], z=x[2])
        stmt("output", label=lab)
    if doc.get("unreachable"):
        names = ", ".join(f"tooth {u['tooth']} {u['flank']}" for u in doc["unreachable"])
        comment(f"unreachable flanks, not in this program: {names}")
    stmt("scan_off")
    stmt("end")
    text = "\n".join(lines) + "\n"
    return SweepProgram(text, len(lines), len(text.encode()), len(sweeps), len(indices), moves)


def check_sweep_syntax(text: str) -> list[str]:
    """Problems of a sweep program (empty when none), each ``"line N: ..."``.

    The lexical rules of :func:`gearsight.outputs.dmis.check_syntax`; every
    statement of a form of :data:`SWEEP_STATEMENTS`; ``DMISMN`` first,
    ``ENDFIL`` last, ``UNITS`` before coordinates; ``F``, ``P``, ``S``, ``RT``
    labels defined once and before use; only recalled sensors selected;
    scanning mode on, a sensor selected, the table turned and a speed set
    before each ``MEAS``; each ``MEAS/GSURF`` block holding exactly one
    ``PAMEAS`` of its own path and the table defined, nothing else; every
    measured feature output after its block.
    """
    stmts, lexical = statements(text)
    led = ProgramLedger(lexical)
    problems, defined = led.problems, led.defined
    units = scanning = speed = False
    for n, st in stmts:
        if st.startswith(COMMENT):
            continue
        where = f"line {n}"
        led.text(where, st)
        hit = _MATCH.match(st)
        if hit is None:
            led.unknown(where, st)
            continue
        kind, g = hit
        led.order(where, kind)
        if kind not in ("header", "units", "mode") and not units and kind != "scan_on":
            problems.append(f"{where}: {kind} before UNITS")
        if led.in_meas is not None and kind not in ("sweep_pameas", "endmes"):
            problems.append(f"{where}: {kind} inside the MEAS block of {led.in_meas}")
        if kind == "units":
            units = True
        elif kind in ("sweep_feature", "sweep_path", "sensor_vec", "table_def"):
            prefix = {"sweep_path": "P", "sensor_vec": "S", "table_def": "RT"}.get(kind, "F")
            led.define(where, prefix, g["label"])
        elif kind == "recall_sensor":
            led.recall(where, g["label"])
        elif kind == "select":
            led.select(where, g["label"])
        elif kind == "table_move":
            led.turn(where, g["label"])
        elif kind == "scan_on":
            scanning = True
        elif kind == "scan_off":
            scanning = False
        elif kind == "sweep_speed":
            speed = True
        elif kind == "sweep_meas":
            if g["label"] not in defined["F"]:
                problems.append(f"{where}: F({g['label']}) measured before its FEAT")
            if not (scanning and led.selected and led.turned and speed):
                problems.append(
                    f"{where}: MEAS before SCNMOD/ON, a SNSLCT, a table move and a FEDRAT"
                )
            if int(g["lines"]) < 2:
                problems.append(f"{where}: a sweep needs 2 lines at least")
            led.open_block(g["label"])
        elif kind == "sweep_pameas":
            if led.in_meas is None:
                problems.append(f"{where}: PAMEAS outside a MEAS block")
            elif g["label"] != led.in_meas or g["label"] not in defined["P"]:
                problems.append(
                    f"{where}: PAMEAS of P({g['label']}) in the block of {led.in_meas}"
                )
            if g["table"] not in defined["RT"]:
                problems.append(f"{where}: PAMEAS with RT({g['table']}) before its ROTDEF")
            led.in_block += 1
        elif kind == "endmes":
            led.close_block(where, "MEAS/GSURF,F({}) has {} PAMEAS")
        elif kind == "output":
            led.report(where, g["label"])
        elif kind == "end":
            led.ended = True
    return led.finish("sweep")


@dataclass(frozen=True)
class ParsedSweep:
    """One sweep read back from a program (mm, rad; gearsight's omega).

    Attributes
    ----------
    label, sensor : str
    lines : int
    start, end : ndarray, shape (3,)
        Measuring point of the first and last line, CMM frame.
    vector : ndarray, shape (3,)
        From the flank to the sensor (-a), CMM frame.
    omega_start, omega_end : float
        Table angle at the first and the last line (rad, in [0, 2 pi)).
    speed : float
        mm/s.
    approach, retract : ndarray, shape (3,)
        The ``GOTO`` before the approach to the first line and after the last,
        part frame at the table angle then.
    first_goto : ndarray, shape (3,)
        The ``GOTO`` onto the first line's measuring point, part frame.
    """

    label: str
    sensor: str
    lines: int
    start: NDArray[np.float64]
    end: NDArray[np.float64]
    vector: NDArray[np.float64]
    omega_start: float
    omega_end: float
    speed: float
    approach: NDArray[np.float64]
    first_goto: NDArray[np.float64]
    retract: NDArray[np.float64]

    def line_poses(self, standoff: float) -> tuple[NDArray, NDArray]:
        """Table angle and CMM-frame emitter of every line the program drives.

        The CMM moves the measuring point uniformly from ``start`` to ``end``
        while the table turns uniformly from ``omega_start`` to ``omega_end``
        (the short way); line l is at the share ``l / (lines - 1)`` of both.
        """
        t = np.linspace(0.0, 1.0, self.lines)
        dw = (self.omega_end - self.omega_start + math.pi) % (2 * math.pi) - math.pi
        omega = self.omega_start + t * dw
        m = self.start[None, :] + t[:, None] * (self.end - self.start)[None, :]
        return omega, m + standoff * self.vector[None, :]


def parse_sweep_program(text: str, dialect: Dialect = DEFAULT_DIALECT) -> list[ParsedSweep]:
    """Read the sweeps of a program written by :func:`build_sweep_program`.

    Raises
    ------
    ValueError
        When a sweep block is not in the writer's order.
    """
    stmts, _ = statements(text)
    hits = [_MATCH.match(st) for _, st in stmts if not st.startswith(COMMENT)]
    out: list[ParsedSweep] = []
    paths: dict[str, dict[str, str]] = {}
    sensor, angle, speed = "", None, None
    gotos: list[NDArray] = []
    pending: dict[str, Any] | None = None

    def f3(g, *names):
        return np.array([float(g[k]) for k in names])

    for hit in hits:
        if hit is None:
            raise ValueError("unknown statement in a sweep program")
        kind, g = hit
        if kind == "select":
            sensor = g["label"]
        elif kind == "sweep_path":
            paths[g["label"]] = g
        elif kind == "sweep_speed":
            speed = float(g["speed"])
        elif kind == "table_move":
            angle = dialect.omega_from_table(float(g["angle"]))
        elif kind == "goto":
            gotos.append(f3(g, "x", "y", "z"))
            if pending is not None:
                pending["retract"] = gotos[-1]
                out.append(ParsedSweep(**pending))
                pending = None
        elif kind == "sweep_meas":
            if len(gotos) < 2 or angle is None or speed is None:
                raise ValueError("a sweep block without its approach, table move or speed")
            p = paths[g["label"]]
            pending = {
                "label": g["label"], "sensor": sensor, "lines": int(g["lines"]),
                "start": f3(p, "x0", "y0", "z0"), "end": f3(p, "x1", "y1", "z1"),
                "vector": f3(p, "i", "j", "k"), "omega_start": angle, "omega_end": math.nan,
                "speed": speed, "approach": gotos[-2], "first_goto": gotos[-1],
                "retract": None,
            }  # fmt: skip
        elif kind == "sweep_pameas":
            assert pending is not None
            angle = dialect.omega_from_table(float(g["angle"]))
            pending["omega_end"] = angle
    return out


__all__ = [
    "SWEEP_STATEMENTS",
    "ParsedSweep",
    "SweepExportOptions",
    "SweepProgram",
    "build_sweep_program",
    "check_sweep_syntax",
    "parse_sweep_program",
    "scanner_label",
    "sweep_label",
]
