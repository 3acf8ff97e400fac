"""The HTML report of a line-scan (sweep) plan: 3D view of stripes and sweeps, and a sweep table.

``gearsight report LS.json`` on a line-scan plan (``docs/line-scanner.md``)
rebuilds every sweep's lines with the planner's kinematics
(:func:`gearsight.metrology.line_scan.sweep_stripe_poses`) and measures a few
of them (:data:`SHOWN_LINES` per sweep: the first, the last and evenly
between) with the stripe windows in the plan's scene
(:func:`gearsight.sight.stripe.measure_stripes`). The 3D view, in the gear
frame at omega = 0, shows per sweep: the measured stripe points of the shown
lines (the *stripes*), the fan's two edge rays from the emitter to the ends
of each shown stripe, and the emitter's path over all lines (the *sweep*: a
helix about the table axis in this frame). The page adds the totals and a
table of the sweeps. Lengths mm, angles deg on the page.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from gearsight import __version__

#: Lines of a sweep whose stripes are drawn (first, last and evenly between).
SHOWN_LINES = 7
#: Trace name prefixes the tests and the legend use.
STRIPE_NAME, FAN_NAME, PATH_NAME = "stripes", "fan edges", "sweep path"


def shown_lines(lines: int, count: int = SHOWN_LINES) -> np.ndarray:
    """Indices (0-based) of the lines drawn: ``count`` evenly from the first to the last."""
    return np.unique(np.round(np.linspace(0, lines - 1, min(count, lines))).astype(int))


def sweep_geometry(doc: dict[str, Any], gear, sensor, scene) -> list[dict[str, Any]]:
    """Per sweep: the emitter path (all lines) and the shown stripes (gear frame at omega 0).

    Returns
    -------
    list of dict
        ``path`` (L, 3); ``lines`` (k,) the shown line indices; ``stripes``, a
        list of (m_i, 3) measured points; ``emitters`` (k, 3); ``points`` the
        number of measured points on the shown lines.
    """
    from gearsight.io.sweep_plan_in import sweeps_of
    from gearsight.metrology.line_scan import sweep_stripe_poses
    from gearsight.sight.stripe import measure_stripes

    sweeps = sweeps_of(doc)
    if not sweeps:
        return []
    poses, owner = sweep_stripe_poses(gear, sweeps)
    out = []
    for k in range(len(sweeps)):
        rows = np.nonzero(owner == k)[0]
        show = rows[shown_lines(rows.size)]
        m = measure_stripes(
            scene, sensor, poses.emitter[show], poses.a[show], poses.o[show],
            poses.tooth[show], poses.flank[show],
        )  # fmt: skip
        stripes = [m.position[i][m.measured[i]] for i in range(show.size)]
        out.append(
            {
                "path": poses.emitter[rows],
                "lines": show - rows[0],
                "stripes": stripes,
                "emitters": poses.emitter[show],
                "points": int(sum(s.shape[0] for s in stripes)),
            }
        )
    return out


def figure_sweeps_3d(doc: dict[str, Any], gear, geoms: list[dict[str, Any]], spec=None):
    """The 3D view of a line-scan plan: gear, scene, and per sweep its stripes, fans and path."""
    import plotly.graph_objects as go

    from gearsight.outputs.report.figure3d import gear_traces, spec_traces
    from gearsight.outputs.report.meshes import gear_mesh
    from gearsight.outputs.report.setups import _f32, setup_colours

    traces: list[Any] = gear_traces(gear, *gear_mesh(gear))
    if spec is not None:
        traces += spec_traces(spec, gear)
    colours = setup_colours(max(1, len(geoms)))
    nan = np.full((1, 3), np.nan)
    for k, (g, s) in enumerate(zip(geoms, doc["sweeps"], strict=True)):
        c = colours[k]
        tag = f"sweep {k + 1} (tooth {s['tooth']} {s['flank']})"
        st = [np.vstack([p, nan]) for p in g["stripes"] if p.shape[0]]
        pts = np.vstack(st) if st else np.zeros((0, 3))
        traces.append(
            go.Scatter3d(x=_f32(pts[:, 0]), y=_f32(pts[:, 1]), z=_f32(pts[:, 2]),
                         mode="lines+markers", marker={"size": 1.5, "color": c},
                         line={"color": c, "width": 4}, name=f"{STRIPE_NAME}: {tag}",
                         legendgroup=f"sw{k}", hoverinfo="name")
        )  # fmt: skip
        fans = []
        for e, p in zip(g["emitters"], g["stripes"], strict=True):
            if p.shape[0]:
                fans += [p[0], e, p[-1], nan[0]]
        fa = np.array(fans) if fans else np.zeros((0, 3))
        traces.append(
            go.Scatter3d(x=_f32(fa[:, 0]), y=_f32(fa[:, 1]), z=_f32(fa[:, 2]), mode="lines",
                         line={"color": c, "width": 1}, name=f"{FAN_NAME}: {tag}",
                         legendgroup=f"sw{k}", showlegend=False, hoverinfo="skip")
        )  # fmt: skip
        path = g["path"]
        traces.append(
            go.Scatter3d(x=_f32(path[:, 0]), y=_f32(path[:, 1]), z=_f32(path[:, 2]),
                         mode="lines", line={"color": c, "width": 6, "dash": "dash"},
                         name=f"{PATH_NAME}: {tag}, {s['lines']} lines", legendgroup=f"sw{k}",
                         hoverinfo="name")
        )  # fmt: skip
    fig = go.Figure(traces)
    fig.update_layout(
        height=720,
        margin={"l": 0, "r": 0, "t": 30, "b": 0},
        scene={"aspectmode": "data", "xaxis_title": "x (mm)", "yaxis_title": "y (mm)",
               "zaxis_title": "z (mm)"},
        legend={"itemsizing": "constant"},
    )  # fmt: skip
    return fig


def sweep_rows(doc: dict[str, Any], gear) -> list[list[str]]:
    """The sweep table: one row of text cells per sweep."""
    from gearsight.io.sweep_plan_in import sweeps_of
    from gearsight.planning.sweeps import line_poses

    rows = []
    for k, s in enumerate(sweeps_of(doc)):
        omega, _, _ = line_poses(gear, s)
        step = abs(s.z_end - s.z_start) / (s.lines - 1)
        a = ", ".join(f"{x:.3f}" for x in s.a)
        rows.append(
            [
                str(k + 1), str(s.tooth), "right" if s.flank > 0 else "left", str(s.index),
                f"({a})", str(s.lines), f"{s.z_start:.3f} → {s.z_end:.3f}", f"{step:.4f}",
                f"{s.speed:.3f}", f"{math.degrees(omega[0]):.3f} → {math.degrees(omega[-1]):.3f}",
                f"{s.time:.3f}",
            ]
        )  # fmt: skip
    return rows


SWEEP_HEADER = ["sweep", "tooth", "flank", "head index", "a (machine)", "lines", "z (mm)",
                "line spacing (mm)", "speed (mm/s)", "table angle (°)", "time (s)"]  # fmt: skip


def render_sweep_html(doc: dict[str, Any], gear, sensor, geoms, spec, title: str = "") -> str:
    """The line-scan report as one self-contained HTML document."""
    import plotly.io as pio

    from gearsight.outputs.report.page import _CSS, _PLOTLY_CONFIG, _e, _table

    fig = figure_sweeps_3d(doc, gear, geoms, spec)
    div = pio.to_html(fig, full_html=False, include_plotlyjs=True, div_id="gearsight-sweeps-3d",
                      config=_PLOTLY_CONFIG, default_width="100%",
                      default_height=f"{fig.layout.height}px", validate=True)  # fmt: skip
    t = doc.get("totals", {})
    dens, area = doc["density"], doc["area"]
    summary = _table(
        ["quantity", "value"],
        [
            ["sweeps", str(len(doc["sweeps"]))],
            ["lines", str(sum(s["lines"] for s in doc["sweeps"]))],
            ["machine time (s)", f"{t.get('time_s', math.nan):.3f}"],
            ["lower bound (s)", f"{t.get('lower_bound_s', math.nan):.3f}"],
            ["time / bound", f"{t.get('bound_ratio', math.nan):.3f}"],
            ["file-order baseline (s)", f"{t.get('baseline_time_s', math.nan):.3f}"],
            ["head changes", str(t.get("head_changes", "–"))],
            ["density cell", f"{dens['cell_arc_mm']:g} mm of arc × {dens['cell_z_mm']:g} mm of z"],
            ["evaluation area", f"roll length {area['roll_length_mm'][0]:.3f} → "
             f"{area['roll_length_mm'][1]:.3f} mm × z {area['z_mm'][0]:.3f} → "
             f"{area['z_mm'][1]:.3f} mm"],
            ["unreachable flanks", ", ".join(f"tooth {u['tooth']} {u['flank']}"
                                             for u in doc.get("unreachable", [])) or "none"],
        ],
    )  # fmt: skip
    shown = sum(len(g["lines"]) for g in geoms)
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>gearsight report: {_e(gear.name or 'gear')} (line scan)</title>",
        f"<style>{_CSS}</style></head><body>",
        f"<h1>Line-scan plan: {_e(gear.name or 'gear')}</h1>",
        f'<p class="sub">{_e(title)} · probe {_e(doc["probe"])} (line scanner: '
        f"{math.degrees(sensor.fan_angle):g}° fan, {sensor.points_per_line} points per line, "
        f"{sensor.line_rate:g} lines/s) · head {_e(doc.get('head', ''))}, mount roll "
        f"{float(doc.get('mount_roll_deg', 0.0)):g}° · scene {_e(doc['scene'])} · gearsight "
        f"{__version__}</p>",
        summary,
        "<h2>3D view: gear, stripes and sweeps</h2>",
        div,
        f'<p class="note">Drawn in the gear frame at ω = 0. Per sweep, one colour: the '
        f"stripes of {SHOWN_LINES} of its lines (first, last and evenly between; "
        f"{shown} lines, {sum(g['points'] for g in geoms)} measured points in all, measured "
        "with the stripe windows in the plan's scene), the fan's edge rays from the emitter "
        "to each stripe's ends, and the emitter's path over every line (dashed: the CMM's "
        "straight move seen from the turning gear is a helix).</p>",
        "<h2>Sweeps in measuring order</h2>",
        _table(SWEEP_HEADER, sweep_rows(doc, gear), left=(2, 4)),
        '<p class="note">z: the placement of the first and the last line; table angle: ω at '
        "the first and the last line (counter-clockwise positive seen from +z); time: approach, "
        "travel and retract of the sweep alone (moves between sweeps are in the total).</p>",
        "</body></html>",
    ]
    return "\n".join(parts) + "\n"


def write_sweep_report(plan_path: str | Path, output: str | Path) -> int:
    """Read a line-scan plan file and write its HTML report atomically; return its size."""
    from gearsight.errors import InputError
    from gearsight.io.files import load_sensor
    from gearsight.io.output import atomic_write
    from gearsight.io.scene_file import load_scene
    from gearsight.io.sweep_plan_in import load_plan_gear, load_sweep_plan
    from gearsight.sight.line_sensor import LineSensor
    from gearsight.sight.scene import Scene

    doc = load_sweep_plan(plan_path)
    gear = load_plan_gear(doc, plan_path).gear
    sensor = load_sensor(doc["probe"])
    if not isinstance(sensor, LineSensor):
        raise InputError("probe", f"{doc['probe']!r} of the plan is not a line scanner")
    spec = load_scene(doc["scene"])
    geoms = sweep_geometry(doc, gear, sensor, Scene(gear, sensor.probe, spec))
    text = render_sweep_html(doc, gear, sensor, geoms, spec, f"plan file {Path(plan_path).name}")
    raw = text.encode("utf-8")
    atomic_write(output, raw)
    return len(raw)
