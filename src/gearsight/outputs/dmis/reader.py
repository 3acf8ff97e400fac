"""The DMIS checker and reader: programs back into gearsight's conventions.

:func:`check_syntax` checks a program against a dialect's forms and DMIS's
lexical rules; :func:`parse_program` reads it back (rad, the gear frame at
omega = 0, counter-clockwise-positive omega) so that a program can be
compared with the plan it came from.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from gearsight.outputs.dmis.dialect import DEFAULT_DIALECT, Dialect, _rot
from gearsight.outputs.dmis.ledger import ProgramLedger
from gearsight.outputs.dmis.text import COMMENT, statements


def check_syntax(text: str, dialect: Dialect = DEFAULT_DIALECT) -> list[str]:
    """Problems of a DMIS program written by :func:`build_program` (empty when none).

    Checks, each reported as ``"line N: ..."``:

    - physical lines of at most 80 characters, printable ASCII, ``$``
      continuations that end, comments as whole ``$$`` lines;
    - statements of at most 256 characters; labels of at most 16 characters;
    - every statement matches a form of ``dialect`` (unknown statements are
      errors), with numbers where the form has numbers;
    - ``DMISMN`` first and ``ENDFIL`` last; ``UNITS`` before any coordinate;
      labels defined once and before use (``F``, ``S``, ``RT``); a sensor
      selected and the table turned before the first measurement;
      ``MEAS`` ... ``ENDMES`` blocks neither nested nor open, each with exactly
      one ``PTMEAS``; nothing but ``PTMEAS`` and ``GOTO`` inside a block;
    - only sensors recalled as calibrated (``RECALL/SA``) selected;
      ``DATDEF``, ``CONST`` and ``DATSET`` using only what exists; with an
      alignment, no plan point measured before the first ``DATSET`` and no
      datum change after the first plan point;
    - every measured or constructed feature reported by an ``OUTPUT``, none
      reported before it was measured.

    A line-scan sweep program (one with ``MEAS/GSURF``) is checked by
    :func:`gearsight.outputs.dmis.sweeps.check_sweep_syntax` instead.

    Parameters
    ----------
    text : str
        The program.
    dialect : Dialect
        The forms to accept.

    Returns
    -------
    list of str
    """
    stmts, lexical = statements(text)
    if any(st.startswith("MEAS/GSURF,") for _, st in stmts):  # a line-scan sweep program
        from gearsight.outputs.dmis.sweeps import check_sweep_syntax

        return check_sweep_syntax(text)
    hits = [(n, st, None if st.startswith(COMMENT) else dialect.match(st)) for n, st in stmts]
    # features the alignment constructs from: measured before the plan, never output alone
    alignment = {
        g[f] for _, _, h in hits if h and h[0] == "const_mid" for g in [h[1]]
        for f in ("first", "second")
    }  # fmt: skip
    has_datums = any(h and h[0] in ("datum_set", "datum_rotate") for _, _, h in hits)
    datums: set[str] = set()
    led = ProgramLedger(lexical)
    problems, actual, defined = led.problems, led.actual, led.defined
    units = aligned = plan_started = False
    coordinate_kinds = {
        "feature", "goto", "ptmeas", "table_def", "table_move", "sensor_ab", "sensor_vec",
        "approach", "retract", "clearance", "face_def", "axis_def",
    }  # fmt: skip
    for n, st, hit in hits:
        if st.startswith(COMMENT):
            continue
        where = f"line {n}"
        led.text(where, st)
        if hit is None:
            led.unknown(where, st)
            continue
        kind, g = hit
        led.order(where, kind)
        if kind in coordinate_kinds and not units:
            problems.append(f"{where}: {kind} before UNITS")
        if led.in_meas is not None and kind not in ("ptmeas", "goto", "endmes"):
            problems.append(f"{where}: {kind} inside the MEAS block of {led.in_meas}")
        if kind == "units":
            units = True
        elif kind in ("feature", "sensor_ab", "sensor_vec", "table_def", "face_def", "axis_def"):
            prefix = {"table_def": "RT", "sensor_ab": "S", "sensor_vec": "S"}.get(kind, "F")
            led.define(where, prefix, g["label"])
        elif kind == "recall_sensor":
            led.recall(where, g["label"])
        elif kind == "select":
            led.select(where, g["label"])
        elif kind == "table_move":
            led.turn(where, g["label"])
        elif kind in ("datum_nominal", "datum_actual"):
            have = defined["F"] if kind == "datum_nominal" else actual
            name = ("F" if kind == "datum_nominal" else "FA") + f"({g['label']})"
            if g["label"] not in have:
                problems.append(f"{where}: DATDEF of {name} before it exists")
            datums.add(g["datum"])
        elif kind == "const_mid":
            for f in ("first", "second"):
                if g[f] not in actual:
                    problems.append(f"{where}: CONST from FA({g[f]}) before it was measured")
            if g["label"] not in defined["F"]:
                problems.append(f"{where}: CONST into F({g['label']}) before its FEAT")
            actual.add(g["label"])
        elif kind in ("datum_set", "datum_rotate"):
            led.define(where, "D", g["label"])
            if kind == "datum_set":
                for f in ("primary", "secondary", "tertiary"):
                    if g[f] not in datums:
                        problems.append(f"{where}: DAT({g[f]}) used before its DATDEF")
                aligned = True
            elif not aligned:
                problems.append(f"{where}: ROTATE before any DATSET")
            if plan_started:
                problems.append(f"{where}: the datum changes after the measurement began")
        elif kind == "meas":
            if led.in_meas is not None:
                problems.append(f"{where}: MEAS inside the MEAS block of {led.in_meas}")
            if g["label"] not in defined["F"]:
                problems.append(f"{where}: F({g['label']}) measured before its FEAT")
            if not led.selected:
                problems.append(f"{where}: measurement before any SNSLCT")
            if not led.turned:
                problems.append(f"{where}: measurement before any table move")
            if g["label"] not in alignment:
                if has_datums and not aligned:
                    problems.append(f"{where}: F({g['label']}) measured before the alignment")
                plan_started = True
            led.open_block(g["label"])
        elif kind == "ptmeas":
            if led.in_meas is None:
                problems.append(f"{where}: PTMEAS outside a MEAS block")
            led.in_block += 1
        elif kind == "endmes":
            led.close_block(where, "MEAS/POINT,F({}),1 has {} PTMEAS")
        elif kind == "output":
            led.report(where, g["label"])
        elif kind == "end":
            led.ended = True
    return led.finish("measured feature")


@dataclass
class ParsedSensor:
    """A sensor definition read back from a program.

    Attributes
    ----------
    label : str
    A_deg, B_deg : float or None
        Head tilt and rotation in gearsight's convention (deg; B modulo 360),
        or None for a vector definition.
    a : ndarray, shape (3,)
        Beam direction in the machine frame (from A/B by the head kinematics,
        or from the vector form).
    o : ndarray, shape (3,) or None
        Triangulation direction (vector form only).
    standoff, range : float or None
        mm, when the form carries them.
    """

    label: str
    A_deg: float | None
    B_deg: float | None
    a: NDArray[np.float64]
    o: NDArray[np.float64] | None
    standoff: float | None
    range: float | None


@dataclass
class ParsedMeasurement:
    """One measurement block read back, in gearsight's conventions.

    Attributes
    ----------
    label : str
        Feature label.
    sensor : str
        Label of the sensor selected.
    table_angle_deg : float
        The commanded table angle in force, as written (deg).
    omega : float
        gearsight's table angle (rad, [0, 2 pi)).
    position, normal : ndarray, shape (3,)
        The nominal (mm) and its normal in the gear frame at omega = 0.
    sample : ndarray, shape (3,)
        The PTMEAS point in the gear frame at omega = 0 (mm).
    a : ndarray, shape (3,)
        Beam direction in the machine frame, from the PTMEAS vector.
    line : int
        Line of the MEAS statement.
    """

    label: str
    sensor: str
    table_angle_deg: float
    omega: float
    position: NDArray[np.float64]
    normal: NDArray[np.float64]
    sample: NDArray[np.float64]
    a: NDArray[np.float64]
    line: int


@dataclass
class ParsedGoto:
    """A ``GOTO`` read back: position of the measuring point (mm, gear frame at omega = 0)."""

    position: NDArray[np.float64]
    omega: float
    sensor: str | None
    line: int


@dataclass
class ParsedProgram:
    """A program read back by :func:`parse_program`.

    ``measurements`` and ``gotos`` are those of the plan's points;
    ``alignment`` and ``alignment_gotos`` those of the alignment block (the
    features a ``CONST`` uses, every pass). ``datums`` lists ``(kind, label,
    angle_deg)`` of each ``DATSET`` (angle None) and ``ROTATE``; ``outputs``
    the labels of every ``OUTPUT``; ``recalled`` the calibrated sensors.
    """

    title: str
    version: str | None
    settings: dict[str, float]
    table: str | None
    sensors: dict[str, ParsedSensor]
    measurements: list[ParsedMeasurement]
    gotos: list[ParsedGoto]
    table_moves: int
    alignment: list[ParsedMeasurement] = field(default_factory=list)
    alignment_gotos: list[ParsedGoto] = field(default_factory=list)
    datums: list[tuple[str, str, float | None]] = field(default_factory=list)
    outputs: list[str] = field(default_factory=list)
    recalled: list[str] = field(default_factory=list)

    @property
    def alignment_passes(self) -> int:
        """DATSET statements: passes of the alignment block."""
        return sum(1 for kind, _, _ in self.datums if kind == "datum_set")


def _f(g: dict[str, str], *names: str) -> NDArray[np.float64]:
    return np.array([float(g[n]) for n in names])


def parse_program(text: str, dialect: Dialect = DEFAULT_DIALECT) -> ParsedProgram:
    """Read a program back into gearsight's conventions.

    Parameters
    ----------
    text : str
        A program that passes :func:`check_syntax` for ``dialect``.
    dialect : Dialect

    Returns
    -------
    ParsedProgram
        Positions in mm in the gear frame at omega = 0, omega in rad
        (counter-clockwise positive), head angles in deg.

    Raises
    ------
    ValueError
        When :func:`check_syntax` finds problems (the first five are quoted).
    """
    problems = check_syntax(text, dialect)
    if problems:
        raise ValueError("not a valid program: " + "; ".join(problems[:5]))
    from gearsight.sight.head import index_positions_from_angles

    stmts, _ = statements(text)
    d = dialect
    hits = [(n, st, d.match(st)) for n, st in stmts if not st.startswith(COMMENT)]
    alignment = {
        h[1][f] for _, _, h in hits if h and h[0] == "const_mid" for f in ("first", "second")
    }
    datum_lines = [n for n, _, h in hits if h and h[0] in ("datum_set", "datum_rotate")]
    last_datum = max(datum_lines, default=0)
    al_meas: list[ParsedMeasurement] = []
    al_gotos: list[ParsedGoto] = []
    datums: list[tuple[str, str, float | None]] = []
    outputs: list[str] = []
    recalled: list[str] = []
    title, version = "", None
    settings: dict[str, float] = {}
    table = None
    sensors: dict[str, ParsedSensor] = {}
    features: dict[str, tuple[NDArray, NDArray]] = {}
    meas: list[ParsedMeasurement] = []
    gotos: list[ParsedGoto] = []
    cur_sensor: str | None = None
    angle_deg, omega = 0.0, 0.0
    moves = 0
    open_meas: tuple[str, int] | None = None

    def to_part(v: NDArray[np.float64]) -> NDArray[np.float64]:
        return v if d.coordinates == "part" else _rot(v, -omega)

    def to_machine(v: NDArray[np.float64]) -> NDArray[np.float64]:
        return _rot(v, omega) if d.coordinates == "part" else v

    for n, _, hit in hits:
        assert hit is not None  # check_syntax passed
        kind, g = hit
        if kind == "header":
            title, version = g["title"], g.get("version")
        elif kind in ("approach", "retract", "clearance"):
            settings[kind] = float(g["dist"])
        elif kind == "table_def":
            table = g["label"]
        elif kind == "sensor_ab":
            A = float(g["A"])
            B = d.head_b_inverse(float(g["B"]))
            a = index_positions_from_angles([math.radians(A)], [math.radians(B)]).a[0]
            sensors[g["label"]] = ParsedSensor(
                g["label"], A, B, a, None, _opt(g, "standoff"), _opt(g, "range")
            )
        elif kind == "sensor_vec":
            a = _f(g, "ai", "aj", "ak") if "ai" in g else -_f(g, "ni", "nj", "nk")
            sensors[g["label"]] = ParsedSensor(
                g["label"], None, None, a, _f(g, "oi", "oj", "ok"),
                _opt(g, "standoff"), _opt(g, "range"),
            )  # fmt: skip
        elif kind == "select":
            cur_sensor = g["label"]
        elif kind == "table_move":
            angle_deg = float(g["angle"])
            omega = d.omega_from_table(angle_deg)
            moves += 1
        elif kind == "feature":
            features[g["label"]] = (
                to_part(_f(g, "x", "y", "z")),
                to_part(_f(g, "i", "j", "k")),
            )
        elif kind == "meas":
            open_meas = (g["label"], n)
        elif kind == "ptmeas":
            assert open_meas is not None and cur_sensor is not None
            label, line = open_meas
            pos, nor = features[label]
            (al_meas if label in alignment else meas).append(
                ParsedMeasurement(
                    label=label,
                    sensor=cur_sensor,
                    table_angle_deg=angle_deg,
                    omega=omega,
                    position=pos,
                    normal=nor,
                    sample=to_part(_f(g, "x", "y", "z")),
                    a=-to_machine(_f(g, "i", "j", "k")),
                    line=line,
                )
            )
        elif kind == "endmes":
            open_meas = None
        elif kind == "goto":
            pg = ParsedGoto(to_part(_f(g, "x", "y", "z")), omega, cur_sensor, n)
            (al_gotos if n < last_datum else gotos).append(pg)
        elif kind == "recall_sensor":
            recalled.append(g["label"])
        elif kind == "datum_set":
            datums.append((kind, g["label"], None))
        elif kind == "datum_rotate":
            datums.append((kind, g["label"], float(g["angle"])))
        elif kind == "output":
            outputs.append(g["label"])
    return ParsedProgram(
        title, version, settings, table, sensors, meas, gotos, moves,
        al_meas, al_gotos, datums, outputs, recalled,
    )  # fmt: skip


def _opt(g: dict[str, str], name: str) -> float | None:
    return float(g[name]) if name in g else None
