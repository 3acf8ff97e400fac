"""Read and validate a plan file written by ``gearsight plan`` (``docs/formats.md``)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from gearsight.errors import InputError
from gearsight.io.plan_columns import expand
from gearsight.io.plan_out import PLAN_SCHEMA_VERSION
from gearsight.io.schema import MAX_COORD_MM

if TYPE_CHECKING:
    from gearsight.sight.probe import Probe

#: How the DMIS program moves from one profile to the next within a fixed setup
#: (``docs/dmis.md``): straight, or through two ``GOTO`` points (the default of a plan without it).
PROFILE_MOVES = ("direct", "clearance")
_SETUP_KEYS = ("setup", "kind", "head", "table_angle", "scans", "measurements")
_HEAD_KEYS = ("index", "A_deg", "B_deg", "a", "o")
_MEAS_KEYS = (
    "point",
    "tooth",
    "flank",
    "section",
    "z",
    "roll",
    "position",
    "normal",
    "probe_position",
    "probe_direction",
    "alpha",
    "phi",
    "time",
)


#: Largest angle a plan may give (rad): a few turns of the rotary table.
MAX_ANGLE_RAD = 100.0
#: Largest time a plan may give (s): a year.
MAX_TIME_S = 3.2e7
#: Largest point or section number a plan may name: a memory limit, since the
#: commands that read a plan hold arrays indexed by point number.
MAX_PLAN_POINTS = 10_000_000


def _num(v: Any, field: str, allow_none: bool = False, limit: float | None = None) -> None:
    if v is None and allow_none:
        return
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise InputError(field, f"must be a finite number, got {v!r}")
    if limit is not None and abs(v) > limit:
        raise InputError(field, f"must lie within +-{limit:g}, got {v!r}")


def _int(v: Any, field: str, lo: int = 0, hi: int | None = None) -> None:
    if isinstance(v, bool) or not isinstance(v, int) or v < lo or (hi is not None and v > hi):
        bound = "" if hi is None else f" and <= {hi}"
        raise InputError(field, f"must be an integer >= {lo}{bound}, got {v!r}")


def _vec3(v: Any, field: str, limit: float = MAX_COORD_MM) -> None:
    if not isinstance(v, list) or len(v) != 3:
        raise InputError(field, f"must be a list of 3 numbers, got {v!r}")
    for x in v:
        _num(x, field, limit=limit)


def _object(v: Any, field: str) -> dict:
    if not isinstance(v, dict):
        raise InputError(field, f"must be an object, got {type(v).__name__}")
    return v


def _list(v: Any, field: str) -> list:
    if not isinstance(v, list):
        raise InputError(field, f"must be a list, got {type(v).__name__}")
    return v


def _ref(m: dict, fm: str, teeth: int | None, n_points: int) -> None:
    """Check a point reference: point, tooth, flank, section within the plan's."""
    for key in ("point", "tooth", "flank", "section"):
        if key not in m:
            raise InputError(f"{fm}.{key}", "is required")
    _int(m["point"], f"{fm}.point", hi=n_points - 1)
    _int(m["tooth"], f"{fm}.tooth", lo=1, hi=teeth)
    _int(m["section"], f"{fm}.section", hi=n_points - 1)
    if m["flank"] not in ("left", "right"):
        raise InputError(f"{fm}.flank", f"must be 'left' or 'right', got {m['flank']!r}")


def parse_plan(doc: Any, path: str = "<plan>") -> dict[str, Any]:
    """Validate a parsed plan document against the plan schema; return it.

    A document in the columnar layout (``docs/formats.md``) is first expanded
    to the row layout in place (:func:`gearsight.io.plan_columns.expand`), so
    every reader sees rows.

    Every command that reads a plan file (``verify``, ``simulate``, ``report``,
    ``export``) calls this first, so no writer meets a malformed value. It
    checks types, ranges (coordinates within :data:`MAX_COORD_MM`, angles
    within :data:`MAX_ANGLE_RAD`, times within :data:`MAX_TIME_S`) and
    references: a tooth number lies in 1..``gear.parameters.teeth``, a head
    index below ``head.index_positions``, a point and a section number below
    :data:`MAX_PLAN_POINTS`.

    Raises
    ------
    InputError
        Naming the first offending field, e.g. ``setups[3].measurements[7].position``.
    """
    if not isinstance(doc, dict):
        raise InputError("plan", f"{path} does not hold a JSON object")
    expand(doc)  # the columnar layout (gearsight.io.plan_columns) read as rows
    if doc.get("kind") != "gearsight.plan":
        raise InputError("kind", f"{path} is not a gearsight plan (kind {doc.get('kind')!r})")
    if doc.get("schema_version") != PLAN_SCHEMA_VERSION:
        raise InputError(
            "schema_version",
            f"{doc.get('schema_version')!r} is not supported (this gearsight reads "
            f"{PLAN_SCHEMA_VERSION})",
        )
    for key in ("gear", "probe", "head", "machine", "setups", "totals", "unreachable"):
        if key not in doc:
            raise InputError(key, "is required in a plan file")
    for key in ("gear", "probe", "head", "machine", "totals"):
        _object(doc[key], key)
    setups = _list(doc["setups"], "setups")
    unreachable = _list(doc["unreachable"], "unreachable")
    params = _object(doc["gear"].get("parameters"), "gear.parameters")
    for key in ("teeth", "face_width"):
        if key not in params:
            raise InputError(f"gear.parameters.{key}", "is required in a plan file")
    teeth = params["teeth"]
    _int(teeth, "gear.parameters.teeth", lo=3, hi=100_000)
    _num(params["face_width"], "gear.parameters.face_width", limit=MAX_COORD_MM)
    n_index = doc["head"].get("index_positions")
    if n_index is not None:
        _int(n_index, "head.index_positions", lo=1)
    if "method" in doc and not isinstance(doc["method"], str):
        raise InputError("method", f"must be a string, got {type(doc['method']).__name__}")
    settings = _object(doc.get("settings", {}), "settings")
    for key, v in settings.items():
        if key == "clearance_mm":
            _num(v, "settings.clearance_mm", limit=MAX_COORD_MM)
            if v < 0:
                raise InputError("settings.clearance_mm", f"must be 0 or more, got {v!r}")
    for key in ("counts",):
        if key in doc["totals"]:
            counts = _object(doc["totals"][key], f"totals.{key}")
            for k, v in counts.items():
                _int(v, f"totals.counts.{k}")
    n_points = MAX_PLAN_POINTS
    for k, s in enumerate(setups):
        f = f"setups[{k}]"
        _object(s, f)
        for key in _SETUP_KEYS:
            if key not in s:
                raise InputError(f"{f}.{key}", "is required")
        _int(s["setup"], f"{f}.setup")
        if s["kind"] not in ("fixed", "rotary_scan"):
            raise InputError(f"{f}.kind", f"must be 'fixed' or 'rotary_scan', got {s['kind']!r}")
        h = _object(s["head"], f"{f}.head")
        for key in _HEAD_KEYS:
            if key not in h:
                raise InputError(f"{f}.head.{key}", "is required")
        _int(h["index"], f"{f}.head.index", hi=None if n_index is None else n_index - 1)
        _num(h["A_deg"], f"{f}.head.A_deg", allow_none=True, limit=360.0)
        _num(h["B_deg"], f"{f}.head.B_deg", allow_none=True, limit=360.0)
        _vec3(h["a"], f"{f}.head.a", limit=2.0)
        _vec3(h["o"], f"{f}.head.o", limit=MAX_COORD_MM)
        _num(s["table_angle"], f"{f}.table_angle", limit=MAX_ANGLE_RAD)
        if "lift_mm" in s:
            _num(s["lift_mm"], f"{f}.lift_mm", limit=MAX_COORD_MM)
            if s["lift_mm"] < 0:
                raise InputError(f"{f}.lift_mm", f"must be 0 or more, got {s['lift_mm']!r}")
        if "profile_moves" in s and s["profile_moves"] not in PROFILE_MOVES:
            raise InputError(
                f"{f}.profile_moves", f"must be 'direct' or 'clearance', got {s['profile_moves']!r}"
            )
        for j, sc in enumerate(_list(s["scans"], f"{f}.scans")):
            fs = f"{f}.scans[{j}]"
            _object(sc, fs)
            _ref({"point": 0, **sc}, fs, teeth, n_points)
        if not _list(s["measurements"], f"{f}.measurements"):
            raise InputError(f"{f}.measurements", "is empty: a setup measures at least one point")
        for j, m in enumerate(s["measurements"]):
            fm = f"{f}.measurements[{j}]"
            _object(m, fm)
            for key in _MEAS_KEYS:
                if key not in m:
                    raise InputError(f"{fm}.{key}", "is required")
            _ref(m, fm, teeth, n_points)
            for key in ("position", "probe_position"):
                _vec3(m[key], f"{fm}.{key}")
            for key in ("normal", "probe_direction"):
                _vec3(m[key], f"{fm}.{key}", limit=2.0)
            _num(m["z"], f"{fm}.z", limit=MAX_COORD_MM)
            for key in ("roll", "alpha", "phi"):
                _num(m[key], f"{fm}.{key}", limit=MAX_ANGLE_RAD)
            _num(m["time"], f"{fm}.time", limit=MAX_TIME_S)
            if m["time"] < 0:
                raise InputError(f"{fm}.time", f"must be 0 or more, got {m['time']!r}")
            if s["kind"] == "rotary_scan":
                if "table_angle" not in m:
                    raise InputError(f"{fm}.table_angle", "is required in a rotary scan")
                _num(m["table_angle"], f"{fm}.table_angle", limit=MAX_ANGLE_RAD)
    for j, u in enumerate(unreachable):
        fu = f"unreachable[{j}]"
        _object(u, fu)
        _ref(u, fu, teeth, n_points)
        for key in ("z", "roll"):
            if key in u:
                _num(u[key], f"{fu}.{key}", limit=MAX_COORD_MM)
        if "reason" in u and not isinstance(u["reason"], str):
            raise InputError(f"{fu}.reason", "must be a string")
    return doc


def load_plan(path: str | Path) -> dict[str, Any]:
    """Read and validate a plan file."""
    from gearsight.io.schema import read_json  # noqa: I001 - limits on size and nesting

    return parse_plan(read_json(path, "plan"), str(path))


def gear_from_plan(doc: dict[str, Any]):
    """Rebuild the :class:`gearsight.geometry.gear.Gear` recorded in a plan document."""
    from gearsight.geometry.gear import Gear

    p = doc["gear"].get("parameters")
    if not isinstance(p, dict):
        raise InputError("gear.parameters", "is required to rebuild the gear")
    try:
        return Gear(**p)
    except InputError:
        raise
    except (TypeError, ValueError, OverflowError, ArithmeticError) as e:
        raise InputError("gear.parameters", f"do not describe a gear: {e}") from None


def finite_number(v: Any, field: str, *, positive: bool = False) -> float:
    """Return ``v`` as a float; refuse bools, non-numbers, NaN, infinity (<= 0 if ``positive``)."""
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise InputError(field, f"must be a finite number, got {v!r}")
    if positive and v <= 0:
        raise InputError(field, f"must be positive, got {v!r}")
    return float(v)


def _pair(v: Any, field: str) -> tuple[float, float]:
    if not isinstance(v, list) or len(v) != 2:
        raise InputError(field, f"must be a list of 2 numbers, got {v!r}")
    return finite_number(v[0], field), finite_number(v[1], field)


def probe_from_plan(doc: dict[str, Any]) -> Probe:
    """Rebuild the :class:`~gearsight.sight.probe.Probe` recorded in a plan document.

    Parameters
    ----------
    doc : dict
        A plan document; its ``probe.parameters`` hold the standoff and range
        (mm), the triangulation angle (rad), the allowable region (rad) and
        the collision constants, as written by :mod:`gearsight.io.plan_out`.

    Returns
    -------
    Probe

    Raises
    ------
    InputError
        If a parameter is missing or malformed (the field is named).
    """
    from gearsight.sight.probe import AllowableRegion, CollisionConstants, PolygonRegion, Probe

    base = "probe.parameters"
    pr = doc.get("probe")
    p = pr.get("parameters") if isinstance(pr, dict) else None
    if not isinstance(p, dict):
        raise InputError(base, "is required to rebuild the probe (or give --probe)")
    for key in ("standoff_mm", "measuring_range_mm", "triangulation_angle", "region", "collision"):
        if key not in p:
            raise InputError(f"{base}.{key}", "is required (or give --probe)")
    theta = finite_number(p["triangulation_angle"], f"{base}.triangulation_angle", positive=True)
    reg = p["region"]
    f = f"{base}.region"
    region: AllowableRegion | PolygonRegion
    if isinstance(reg, dict) and "vertices" in reg:
        verts = reg["vertices"]
        if not isinstance(verts, list) or len(verts) < 3:
            raise InputError(f"{f}.vertices", "must list at least 3 [alpha, phi] pairs (rad)")
        region = PolygonRegion(np.array([_pair(v, f"{f}.vertices") for v in verts]))
    elif isinstance(reg, dict):
        names = ("alpha1_max", "phi2_max", "alpha2_max", "phi3_max", "alpha3_min", "alpha3_max")
        for k in names:
            if k not in reg:
                raise InputError(f"{f}.{k}", "is required (or give --probe)")
        region = AllowableRegion(**{k: finite_number(reg[k], f"{f}.{k}") for k in names})
    else:
        raise InputError(f, "cannot be rebuilt from the plan file; give --probe")
    col = p["collision"]
    f = f"{base}.collision"
    if not isinstance(col, dict):
        raise InputError(f, "must be an object")
    for k in ("c_a", "c_o_max", "c_o"):
        if k not in col:
            raise InputError(f"{f}.{k}", "is required (or give --probe)")
    coll = CollisionConstants(
        c_a=_pair(col["c_a"], f"{f}.c_a"),
        c_o_max=_pair(col["c_o_max"], f"{f}.c_o_max"),
        c_o=finite_number(col["c_o"], f"{f}.c_o", positive=True),
    )
    return Probe(
        name=str(pr.get("name", "")),
        standoff=finite_number(p["standoff_mm"], f"{base}.standoff_mm", positive=True),
        measuring_range=finite_number(
            p["measuring_range_mm"], f"{base}.measuring_range_mm", positive=True
        ),
        triangulation_angle=theta,
        region=region,
        collision=coll,
        source=str(pr.get("source", "")),
    )
