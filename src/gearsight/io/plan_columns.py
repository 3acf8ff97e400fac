"""The compact (columnar) layout of a plan file's measurements, its writer and its reader.

In the default layout (``"rows"``) each setup's ``measurements`` is a list of
objects, one per measured point, written one number per line. In the
columnar layout (``docs/formats.md``, "Compact plan files") it is one object
of arrays, each written on one line::

    "measurements": {"layout": "columns", "count": n,
                     "point": [...n ints], "tooth": [...], "flank": [...names],
                     "section": [...], "z": [...], "roll": [...],
                     "position": [x0, y0, z0, x1, ...3n], "normal": [...3n],
                     "probe_position": [...3n], "probe_direction": [ax, ay, az],
                     "alpha": [...], "phi": [...], "time": [...],
                     "table_angle": [...]            (rotary scans only),
                     "margin_region": [...], "margin_table_angle": [...] (when planned)}

The numbers are the very floats of the row layout (rounded by the same
:func:`gearsight.io.output._r`), so :func:`expand` gives back the row
document exactly, and :func:`gearsight.io.plan_in.parse_plan` expands a
columnar file before it validates it: every command that reads a plan reads
both layouts alike. ``probe_direction`` is the setup's one approach vector,
which the row layout repeats in each measurement.

The arrays of one setup are computed vectorised (:func:`setup_arrays`), and
turned into text a chunk at a time, with ``json``'s C encoder.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gearsight.errors import InputError
from gearsight.geometry.flank import FLANK_NAMES
from gearsight.geometry.frames import rotate_z
from gearsight.sight.probe import orientation_angles
from gearsight.sight.region_margin import region_margin

#: The value of a columnar ``measurements`` object's ``layout``.
COLUMNS = "columns"
#: The plan layouts a writer offers.
LAYOUTS = ("rows", COLUMNS)
#: Values turned into Python floats at a time (bounds memory).
CHUNK = 65536

_VEC = ("position", "normal", "probe_position")
_SCALAR = ("point", "tooth", "flank", "section", "z", "roll", "alpha", "phi", "time")


#: :func:`round_half_even` is exact where ``|x| * 10**nd`` is below this.
_EXACT_BELOW = 2.0**50
_SPLIT = 134217729.0  # 2**27 + 1, Dekker's splitter


def _split(x: NDArray) -> tuple[NDArray, NDArray]:
    c = _SPLIT * x
    hi = c - (c - x)
    return hi, x - hi


def round_half_even(a: NDArray, nd: int = 12) -> NDArray:
    """``round(x, nd)`` of Python for every element, vectorised and exact, shape of ``a``.

    Python rounds the exact decimal value of ``x`` to ``nd`` decimals (half to
    even) and returns the double nearest to it. With ``s = 10**nd`` and
    ``|x| s < 2**50``, that is ``k / s`` with ``k`` the integer nearest to the
    exact product ``x s`` (one correctly rounded division of exact doubles).
    The product ``p = fl(x s)`` is made exact as ``p + e`` by Dekker's
    two-product, ``k = rint(p)`` is corrected by the sign of the exact
    remainder ``(p - k) + e`` beyond one half, and ties go to the even ``k``.
    Elements with ``|x s|`` at or above :data:`_EXACT_BELOW` (and non-finite
    ones) use Python's ``round`` itself. ``tests/test_plan_columns.py`` compares the
    two on random, tie and near-tie values.
    """
    x = np.asarray(a, float)
    sc = float(10**nd)
    with np.errstate(over="ignore", invalid="ignore"):  # the huge ones go to round below
        p = x * sc
        xh, xl = _split(x)
        sh, sl = _split(np.float64(sc))
        e = ((xh * sh - p) + xh * sl + xl * sh) + xl * sl  # x * sc == p + e exactly
        k = np.rint(p)
        d = p - k  # exact, |d| <= 1/2; the exact remainder is d + e, compared without rounding
        hi, lo = 0.5 - d, -0.5 - d  # exact where they matter (Sterbenz), |e| <= 1/4 elsewhere
        lower = np.where(e < lo, k - 1, np.where(e == lo, np.nan, k))  # nan: a tie below
        k = np.where(e > hi, k + 1, np.where(e == hi, np.inf, lower))  # inf: a tie above
        if not np.all(np.isfinite(k)):
            base = np.rint(p)
            below, above = np.isnan(k), np.isinf(k)
            for m, a, b in ((below, base - 1, base), (above, base, base + 1)):
                k = np.where(m, np.where(np.fmod(a, 2) == 0, a, b), k)
        out = k / sc
    slow = ~(np.abs(p) < _EXACT_BELOW)
    if np.any(slow):
        out = np.array(out)
        out[slow] = [round(v, nd) if np.isfinite(v) else v for v in x[slow].tolist()]
    return out


def _round_list(a: NDArray, nd: int = 12) -> list[float]:
    """``[_r(x, nd) for x in a]`` (the row layout's rounding), as a list."""
    return round_half_even(np.asarray(a, float).ravel(), nd).tolist()


def setup_arrays(plan, s, points, index, probe) -> dict[str, NDArray]:
    """The measurement values of one setup as arrays, before rounding, in row order.

    Parameters
    ----------
    plan : gearsight.planning.plan.Plan
    s : gearsight.planning.plan_model.Setup
    points : gearsight.geometry.points.InspectionPoints
    index : gearsight.sight.head.IndexPositions
    probe : gearsight.sight.probe.Probe

    Returns
    -------
    dict of ndarray
        ``point``, ``tooth``, ``flank`` (codes), ``section`` shape (n,) int;
        ``z`` (mm), ``roll``, ``alpha``, ``phi`` (rad), ``time`` (s),
        ``margin_region`` (rad) shape (n,); ``position``, ``normal`` (gear
        frame at omega = 0), ``probe_position`` (machine frame, mm) shape
        (n, 3); ``probe_direction`` shape (3,); ``table_angle`` (rad, rotary
        scans) and ``margin_table_angle`` (rad, when the plan has table
        margins) shape (n,).
    """
    a, o = index.a[s.index], index.o[s.index]
    p = np.asarray(s.points, np.int64)
    pos_m = rotate_z(points.position[p], s.point_omega)
    n_m = rotate_z(points.normal[p], s.point_omega)
    alpha, phi = orientation_angles(n_m, a, o)
    out = {
        "point": p,
        "tooth": points.tooth[p],
        "flank": points.flank[p],
        "section": points.section[p],
        "z": points.z[p],
        "roll": points.roll[p],
        "position": points.position[p],
        "normal": points.normal[p],
        "probe_position": pos_m - probe.standoff * a,
        "probe_direction": np.asarray(a, float),
        "alpha": alpha,
        "phi": phi,
        "time": plan.measurement_time[p],
    }
    if s.kind == "rotary_scan":
        out["table_angle"] = np.asarray(s.point_omega, float)
    out["margin_region"] = region_margin(probe.region, alpha, phi)
    if plan.table_margin.size:
        out["margin_table_angle"] = plan.table_margin[p]
    return out


def _values(key: str, a: NDArray) -> list:
    """A column's JSON values: ints, flank names, or floats rounded as the row layout rounds."""
    if key in ("point", "tooth", "section"):
        return [int(v) for v in np.asarray(a).ravel().tolist()]
    if key == "flank":
        return [FLANK_NAMES[int(v)] for v in np.asarray(a).ravel().tolist()]
    return _round_list(a, 6 if key == "time" else 12)


def _strings(key: str, a: NDArray) -> list[str]:
    """A column slice's JSON tokens (flat): ints, quoted flank names, rounded floats' repr."""
    v = _values(key, a)
    if key == "flank":
        return [json.dumps(x) for x in v]
    return list(map(repr, v)) if key not in ("point", "tooth", "section") else list(map(str, v))


def setup_strings(arrays: dict[str, NDArray], lo: int, hi: int) -> dict[str, list[str]]:
    """The JSON tokens of measurements ``lo:hi`` of one setup, per column (flat for vectors).

    ``probe_direction`` is the setup's one vector. The CSV takes the same
    tokens (``repr`` of a float is its JSON text), so each float is formatted once.
    """
    return {
        key: _strings(key, a if key == "probe_direction" else a[lo:hi]) for key, a in arrays.items()
    }


def columns_chunks(arrays: dict[str, NDArray], depth: int, strings=None, chunk: int = CHUNK):
    """The text of a setup's columnar ``measurements`` object, one member a line.

    ``strings`` (:func:`setup_strings` of the whole setup) is used when given;
    else each column is formatted ``chunk`` values at a time.
    """
    pad = "\n" + " " * (depth + 1)
    n = int(arrays["point"].size)
    yield "{" + pad + f'"layout": "{COLUMNS}",' + pad + f'"count": {n}'
    for key, a in arrays.items():
        yield "," + pad + json.dumps(key) + ": ["
        if strings is not None:
            yield ",".join(strings[key])
        else:
            flat = np.asarray(a).reshape(len(a), -1) if key != "probe_direction" else a[None]
            rows = max(1, chunk // flat.shape[1])
            for lo in range(0, flat.shape[0], rows):
                yield ("," if lo else "") + ",".join(_strings(key, flat[lo : lo + rows]))
        yield "]"
    yield "\n" + " " * depth + "}"


def compact(doc: dict[str, Any]) -> dict[str, Any]:
    """A row-layout plan document with each setup's measurements as columns (a new dict).

    The values are taken as they are (already rounded), so :func:`expand`
    returns an equal document. Setups without measurements keep ``[]``.
    """
    out = dict(doc)
    out["setups"] = []
    for s in doc["setups"]:
        ms = s["measurements"]
        e = dict(s)
        if ms:
            cols: dict[str, Any] = {"layout": COLUMNS, "count": len(ms)}
            for key in _SCALAR[:6]:
                cols[key] = [m[key] for m in ms]
            for key in _VEC:
                cols[key] = [v for m in ms for v in m[key]]
            cols["probe_direction"] = ms[0]["probe_direction"]
            if any(m["probe_direction"] != ms[0]["probe_direction"] for m in ms):
                raise ValueError("a setup's measurements have different probe directions")
            for key in ("alpha", "phi", "time"):
                cols[key] = [m[key] for m in ms]
            if "table_angle" in ms[0]:
                cols["table_angle"] = [m["table_angle"] for m in ms]
            if "margin" in ms[0]:
                cols["margin_region"] = [m["margin"]["region"] for m in ms]
                if "table_angle" in ms[0]["margin"]:
                    cols["margin_table_angle"] = [m["margin"]["table_angle"] for m in ms]
            e["measurements"] = cols
        out["setups"].append(e)
    return out


def compact_json(doc: dict[str, Any]) -> str:
    """The text of a columnar plan document: ``to_json`` but each column on one line."""
    from gearsight.io.output import to_json

    marks = {}
    shell = dict(doc)
    shell["setups"] = []
    for k, s in enumerate(doc["setups"]):
        e = dict(s)
        if isinstance(s["measurements"], dict):
            mark = f"\x00gearsight-columns:{k}"
            marks[json.dumps(mark)] = s["measurements"]
            e["measurements"] = mark
        shell["setups"].append(e)
    text = to_json(shell)
    for mark, cols in marks.items():
        pad = "\n" + " " * 4
        parts = [
            json.dumps(key) + ": " + json.dumps(v, separators=(",", ":"), allow_nan=False)
            for key, v in cols.items()
        ]
        body = "{" + pad + ("," + pad).join(parts) + "\n   }"
        text = text.replace(mark, body, 1)
    return text


def _column(cols: dict, key: str, n: int, width: int, field: str, kinds) -> list:
    v = cols.get(key)
    if not isinstance(v, list):
        raise InputError(f"{field}.{key}", "is required: a list")
    if len(v) != n * width:
        raise InputError(f"{field}.{key}", f"must hold {n * width} values, got {len(v)}")
    for x in v:
        if isinstance(x, bool) or not isinstance(x, kinds):
            raise InputError(f"{field}.{key}", f"must hold only {kinds[0].__name__}s, got {x!r}")
    return v


def expand(doc: dict[str, Any]) -> dict[str, Any]:
    """A plan document in the row layout: each columnar ``measurements`` expanded (in place).

    A document in the row layout is returned as it is.

    Raises
    ------
    InputError
        Naming the setup's column that is missing or of the wrong length or type.
    """
    setups = doc.get("setups") if isinstance(doc, dict) else None
    if not isinstance(setups, list):
        return doc
    for k, s in enumerate(setups):
        if not isinstance(s, dict) or not isinstance(s.get("measurements"), dict):
            continue
        f = f"setups[{k}].measurements"
        cols = s["measurements"]
        if cols.get("layout") != COLUMNS:
            raise InputError(f"{f}.layout", f"must be '{COLUMNS}', got {cols.get('layout')!r}")
        n = cols.get("count")
        if isinstance(n, bool) or not isinstance(n, int) or n < 0:
            raise InputError(f"{f}.count", f"must be an integer >= 0, got {n!r}")
        num = (int, float)
        c = {
            key: _column(cols, key, n, 1, f, (int,) if key != "flank" else (str,))
            for key in ("point", "tooth", "flank", "section")
        }
        for key in ("z", "roll", "alpha", "phi", "time"):
            c[key] = _column(cols, key, n, 1, f, num)
        for key in _VEC:
            c[key] = _column(cols, key, n, 3, f, num)
        a = _column(cols, "probe_direction", 1, 3, f, num)
        extra = [k2 for k2 in ("table_angle", "margin_region", "margin_table_angle") if k2 in cols]
        for key in extra:
            c[key] = _column(cols, key, n, 1, f, num)
        known = {"layout", "count", "probe_direction", *c}
        unknown = sorted(set(cols) - known)
        if unknown:
            raise InputError(f"{f}.{unknown[0]}", "is not a member of columnar measurements")
        rows = []
        for j in range(n):
            m = {key: c[key][j] for key in ("point", "tooth", "flank", "section", "z", "roll")}
            for key in _VEC:
                m[key] = c[key][3 * j : 3 * j + 3]
            m["probe_direction"] = list(a)
            for key in ("alpha", "phi", "time"):
                m[key] = c[key][j]
            if "table_angle" in c:
                m["table_angle"] = c["table_angle"][j]
            if "margin_region" in c:
                m["margin"] = {"region": c["margin_region"][j]}
                if "margin_table_angle" in c:
                    m["margin"]["table_angle"] = c["margin_table_angle"][j]
            rows.append(m)
        s["measurements"] = rows
    return doc


def csv_rows(entry: dict[str, Any], strings: dict[str, list[str]]) -> str:
    """The ``plan.csv`` lines of some measurements of one setup, from their tokens.

    ``strings`` is :func:`setup_strings` of those measurements. The bytes are
    those of :func:`gearsight.io.plan_out.measurements_csv` on the row layout
    (``tests/test_plan_columns.py``): ``repr`` of each float, ``str`` of each
    int, an empty field for ``None`` or a missing margin; the strings (kind,
    flank names) need no quoting.
    """
    n = len(strings["point"])
    if n == 0:
        return ""
    h = entry["head"]

    def const(v) -> list[str]:
        f = "" if v is None else repr(v) if isinstance(v, float) else str(v)
        return [f] * n

    cols: list[list[str]] = [const(entry["setup"]), const(entry["kind"]), const(h["A_deg"])]
    cols.append(const(h["B_deg"]))
    cols.append(strings["table_angle"] if "table_angle" in strings else const(entry["table_angle"]))
    cols += [strings["point"], strings["tooth"], [f[1:-1] for f in strings["flank"]]]
    cols += [strings[key] for key in ("section", "z", "roll")]
    for key in _VEC:
        cols += [strings[key][i::3] for i in range(3)]
    cols += [[f] * n for f in strings["probe_direction"]]
    cols += [strings[key] for key in ("alpha", "phi", "time", "margin_region")]
    cols.append(strings.get("margin_table_angle") or const(""))
    return "\n".join(map(",".join, zip(*cols, strict=True))) + "\n"
