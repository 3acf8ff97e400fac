"""A streaming writer of ``plan.json`` and ``plan.csv``, in bounded memory.

The bytes are exactly those of :mod:`gearsight.io.plan_out`'s document and CSV;
only a chunk of measurements exists as Python objects at a time.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path
from typing import Any

#: Measurements of a setup turned into JSON at a time (bounds memory).
WRITE_CHUNK = 16384


def _dumps(obj: Any) -> str:
    return json.dumps(obj, indent=1, ensure_ascii=False, allow_nan=False)


def _indent(text: str, depth: int) -> str:
    """Re-indent JSON written at depth 0 to ``depth`` (JSON strings hold no raw newline)."""
    return text.replace("\n", "\n" + " " * depth)


def write_plan_files(
    folder: str | Path,
    plan,
    gear,
    gear_path: str,
    points,
    index,
    head_name: str,
    probe,
    times,
    machine_name: str,
    comparison: dict | None = None,
    chunk: int = WRITE_CHUNK,
    extra: dict[str, Any] | None = None,
    layout: str = "rows",
) -> dict[str, dict[str, Any]]:
    """Write ``plan.json`` and ``plan.csv`` into a folder, a piece at a time.

    The bytes are exactly those of ``to_json(plan_document(...))`` and
    ``measurements_csv(...)`` (:mod:`gearsight.io.plan_out`), but at most
    ``chunk`` measurements exist as Python objects at once, so a plan with
    800 000 measurements is written in bounded memory. ``extra`` holds
    top-level members set on the document after it is built, as
    ``doc[key] = value`` (``visibility``, ``verification``): a new key goes
    to the document's tail, a key the document has keeps its place.

    Returns
    -------
    dict
        ``{"plan.json": {"bytes", "sha256"}, "plan.csv": {...}}``.
    """
    from gearsight.io.output import to_json
    from gearsight.io.plan_columns import CHUNK as COLUMN_CHUNK
    from gearsight.io.plan_columns import (
        COLUMNS,
        LAYOUTS,
        columns_chunks,
        csv_rows,
        setup_arrays,
        setup_strings,
    )
    from gearsight.io.plan_out import measurements_csv, plan_document

    if layout not in LAYOUTS:
        raise ValueError(f"layout must be one of {LAYOUTS}, got {layout!r}")

    folder = Path(folder)

    def document(setups, **kw):
        p = dataclasses.replace(plan, setups=setups, **kw)
        doc = plan_document(
            p, gear, gear_path, points, index, head_name, probe, times, machine_name, comparison
        )
        doc.update(extra or {})
        return doc

    text = to_json(document([]))
    key = '\n "setups": [],\n'
    if text.count(key) != 1:
        raise RuntimeError("plan document layout changed: cannot find its setups list")
    head, tail = text.split(key)
    out = {name: {"bytes": 0, "sha256": hashlib.sha256()} for name in ("plan.json", "plan.csv")}
    with (
        open(folder / "plan.json", "w", encoding="utf-8", newline="") as fj,
        open(folder / "plan.csv", "w", encoding="utf-8", newline="") as fc,
    ):

        def put(f, name: str, s: str) -> None:
            b = s.encode("utf-8")
            out[name]["bytes"] += len(b)
            out[name]["sha256"].update(b)
            f.write(s)

        put(fj, "plan.json", head + '\n "setups": [')
        put(fc, "plan.csv", measurements_csv({"setups": []}))
        for k, s in enumerate(plan.setups):
            put(fj, "plan.json", ("," if k else "") + "\n  ")
            n = int(s.points.size)
            if layout == COLUMNS:
                empty = dataclasses.replace(s, points=s.points[:0], point_omega=s.point_omega[:0])
                entry = document([empty], unreachable=[])["setups"][0]
                entry["setup"] = k
                e_head, tail_e = _dumps(entry).split('\n "measurements": []')
                put(fj, "plan.json", _indent(e_head, 2) + '\n   "measurements": ')
                if n:
                    arrays = setup_arrays(plan, s, points, index, probe)
                    # each float formatted once when the setup's tokens fit a bound
                    whole = setup_strings(arrays, 0, n) if n <= COLUMN_CHUNK else None
                    for piece in columns_chunks(arrays, 3, whole):
                        put(fj, "plan.json", piece)
                    for lo in range(0, n, chunk):
                        hi = min(lo + chunk, n)
                        part = (
                            setup_strings(arrays, lo, hi)
                            if whole is None
                            else {
                                key: v
                                if key == "probe_direction"
                                else v[lo * (len(v) // n) : hi * (len(v) // n)]
                                for key, v in whole.items()
                            }
                        )
                        put(fc, "plan.csv", csv_rows(entry, part))
                else:
                    put(fj, "plan.json", "[]")
                put(fj, "plan.json", _indent(tail_e, 2))
                continue
            tail_e = ""
            for lo in range(0, max(n, 1), chunk):
                piece = dataclasses.replace(
                    s, points=s.points[lo : lo + chunk], point_omega=s.point_omega[lo : lo + chunk]
                )
                entry = document([piece], unreachable=[])["setups"][0]
                entry["setup"] = k
                meas = entry["measurements"]
                if lo == 0:
                    e_head, tail_e = _dumps({**entry, "measurements": []}).split(
                        '\n "measurements": []'
                    )
                    put(fj, "plan.json", _indent(e_head, 2) + '\n   "measurements": [')
                if meas:
                    body = _dumps(meas)[1:-2]  # the items, without "[" and "\n]"
                    put(fj, "plan.json", ("," if lo else "") + _indent(body, 3))
                    rows = measurements_csv({"setups": [entry]})
                    put(fc, "plan.csv", rows[rows.index("\n") + 1 :])
            put(fj, "plan.json", ("\n   ]" if n else "]") + _indent(tail_e, 2))
        put(fj, "plan.json", ("\n ]" if plan.setups else "]") + ",\n" + tail)
    return {
        name: {"bytes": v["bytes"], "sha256": v["sha256"].hexdigest()} for name, v in out.items()
    }
