"""The report's 3D view.

Owns :func:`figure_3d`: gear, inspected flanks, probe poses, beams and points
by setup, and the camera presets that frame them.
"""

from __future__ import annotations

import html
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gearsight.geometry.flank import RIGHT
from gearsight.geometry.frames import rotate_z
from gearsight.geometry.points import InspectionPoints
from gearsight.outputs.report.data import ReportData
from gearsight.outputs.report.meshes import flank_patches, gear_mesh, gear_outline, probe_body
from gearsight.outputs.report.setups import (
    VIOLATION_COLOUR,
    _colour_args,
    _f32,
    _legend_groups,
    _segments,
    _SetupGeometry,
    _vec_txt,
    setup_geometry,
)

_GEAR_COLOUR = "#c3c8cf"
_FLANK_COLOUR = "#f2d58c"
_OUTLINE_COLOUR = "#4a4f57"


def gear_traces(gear, v: np.ndarray, t: np.ndarray) -> list[Any]:
    """The gear's mesh ``(v, t)`` (:func:`gear_mesh`) and its tip and root outline on both faces.

    Gear frame, mm.
    """
    import plotly.graph_objects as go

    traces: list[Any] = []
    traces.append(
        mesh3d(
            v,
            t,
            color=_GEAR_COLOUR,
            flatshading=False,
            lighting={"ambient": 0.5, "diffuse": 0.75, "specular": 0.15, "roughness": 0.7},
            lightposition={"x": 1000, "y": 500, "z": 2000},
            name=f"gear ({gear.teeth} teeth)",
            showlegend=True,
            hoverinfo="skip",
        )
    )
    ring = gear_outline(gear)
    ring = np.vstack([ring, ring[:1]])
    lines = []
    for z in (0.0, gear.face_width):
        r3 = rotate_z(np.column_stack([ring, np.zeros(len(ring))]), gear.twist_rate * z)
        r3[:, 2] = z
        lines += [r3, np.full((1, 3), np.nan)]
    ol = np.vstack(lines)
    traces.append(
        go.Scatter3d(
            x=_f32(ol[:, 0]),
            y=_f32(ol[:, 1]),
            z=_f32(ol[:, 2]),
            mode="lines",
            line={"color": _OUTLINE_COLOUR, "width": 2},
            name="tip and root outline (both faces)",
            hoverinfo="skip",
        )
    )
    return traces


def figure_3d(data: ReportData):
    """The 3D view: gear, inspected flanks, probe poses, beams and points by setup.

    Everything is drawn in the gear frame at omega = 0: a setup's probe is
    shown where it stands relative to the gear, i.e. its machine-frame pose
    turned by ``-omega``. Per setup: its points; beams from the laser exit to
    the first, middle and last point of each profile (all beams on demand);
    and, at its middle measurement, a schematic probe body with the laser
    beam and the receiver's line of sight.

    Returns
    -------
    plotly.graph_objects.Figure
    """
    import plotly.graph_objects as go

    gear, doc, probe = data.gear, data.doc, data.probe
    v, t = gear_mesh(gear)
    traces: list[Any] = gear_traces(gear, v, t)
    traces += scene_traces(doc, gear)
    geoms = setup_geometry(data)
    if geoms:
        measured = np.unique(np.concatenate([g.rows for g in geoms]))
        fv, ft, labels = flank_patches(gear, _subset(data.points, measured))
        traces.append(
            mesh3d(
                fv,
                ft,
                color=_FLANK_COLOUR,
                flatshading=False,
                lighting={"ambient": 0.6, "diffuse": 0.6, "specular": 0.1},
                name="inspected flanks (inspected roll range)",
                showlegend=True,
                text=labels,
                hovertemplate="%{text}<extra></extra>",
            )
        )
    n_setups = len(doc["setups"])
    s_off, c_o = probe.standoff, probe.collision.c_o
    extent, focus = [v], []
    every: list[Any] = []
    for group, label, gs in _legend_groups(geoms):
        pos = np.vstack([g.position for g in gs])
        focus += [pos, *[g.probe for g in gs]]
        extent += [g.probe for g in gs]
        points = data.points
        rows = np.concatenate([g.rows for g in gs])
        custom = np.column_stack(
            [
                points.tooth[rows],
                points.section[rows],
                points.roll[rows],
                np.concatenate([g.omega for g in gs]),
                np.degrees([m["alpha"] for g in gs for m in g.setup["measurements"]]),
                np.degrees([m["phi"] for g in gs for m in g.setup["measurements"]]),
                np.repeat([g.setup["setup"] for g in gs], [len(g.rows) for g in gs]),
            ]
        )
        flank_txt = ["right" if f == RIGHT else "left" for f in points.flank[rows]]
        traces.append(
            go.Scatter3d(
                x=_f32(pos[:, 0]),
                y=_f32(pos[:, 1]),
                z=_f32(pos[:, 2]),
                mode="markers",
                marker={"size": 3.5, **_colour_args(gs, [len(g.rows) for g in gs], n_setups)},
                name=label,
                legendgroup=group,
                customdata=_f32(custom),
                text=flank_txt,
                hovertemplate=(
                    "setup %{customdata[6]}<br>tooth %{customdata[0]} %{text} flank, section "
                    "%{customdata[1]}<br>roll β = %{customdata[2]:.3f} rad<br>table ω = "
                    "%{customdata[3]:.3f} rad<br>α = %{customdata[4]:.1f}°, φ = "
                    "%{customdata[5]:.1f}°<extra></extra>"
                ),
            )
        )
        for kind in ("sample", "every"):
            segs, counts = [], []
            for g in gs:
                sel = _beam_sample(points.scan[g.rows]) if kind == "sample" else slice(None)
                segs.append(_segments(g.probe[sel], g.position[sel]))
                counts.append(segs[-1].shape[0])
            beams = np.vstack(segs)
            trace = go.Scatter3d(
                x=_f32(beams[:, 0]),
                y=_f32(beams[:, 1]),
                z=_f32(beams[:, 2]),
                mode="lines",
                line={
                    "width": 1.5 if kind == "sample" else 1,
                    **_colour_args(gs, counts, n_setups),
                },
                opacity=0.6 if kind == "sample" else 0.3,
                legendgroup=group if kind == "sample" else "every-beam",
                showlegend=False,
                name=f"{label}: beams",
                hoverinfo="skip",
            )
            (traces if kind == "sample" else every).append(trace)
        bodies, tris, sights, n_body, n_sight = [], [], [], [], []
        for g in gs:
            j = len(g.rows) // 2
            bv, bt = probe_body(g.probe[j], g.a[j], g.o[j], s_off, c_o)
            tris.append(bt + 8 * len(bodies))
            bodies.append(bv)
            n_body.append(8)
            lens = g.probe[j] + c_o * s_off * g.o[j]
            sights.append(np.array([g.probe[j], g.position[j], lens, [np.nan] * 3]))
            n_sight.append(4)
        bv, bt, sight = np.vstack(bodies), np.vstack(tris), np.vstack(sights)
        extent.append(bv)
        h = gs[0].setup["head"]
        body_colour = _colour_args(gs, n_body, n_setups)
        if "colorscale" in body_colour:
            body_colour = {
                "intensity": body_colour["color"],
                "intensitymode": "vertex",
                "colorscale": body_colour["colorscale"],
                "cmin": body_colour["cmin"],
                "cmax": body_colour["cmax"],
                "showscale": False,
            }
        traces.append(
            mesh3d(
                bv,
                bt,
                opacity=0.55,
                flatshading=True,
                legendgroup=group,
                showlegend=False,
                name=f"{label}: probe",
                hovertemplate=(
                    "probe (schematic body)<br>a = "
                    f"{_vec_txt(h['a'])}, o = {_vec_txt(h['o'])} (machine frame)<br>"
                    f"standoff {s_off:g} mm<extra></extra>"
                ),
                **body_colour,
            )
        )
        traces.append(
            go.Scatter3d(
                x=_f32(sight[:, 0]),
                y=_f32(sight[:, 1]),
                z=_f32(sight[:, 2]),
                mode="lines",
                line={"width": 5, **_colour_args(gs, n_sight, n_setups)},
                legendgroup=group,
                showlegend=False,
                name=f"{label}: laser beam and line of sight",
                hovertemplate="laser beam and receiver line of sight<extra></extra>",
            )
        )
    if every:
        for tr in every:
            tr.visible = "legendonly"
        every[0].showlegend = True
        every[0].name = "beams to every point (all setups)"
        traces += every
    unreach = data.rows([u["point"] for u in doc["unreachable"]])
    if unreach.size:
        p = data.points.position[unreach]
        traces.append(
            go.Scatter3d(
                x=_f32(p[:, 0]),
                y=_f32(p[:, 1]),
                z=_f32(p[:, 2]),
                mode="markers",
                marker={"size": 3, "color": "black", "symbol": "x"},
                name=f"unreachable points ({unreach.size})",
                text=[u["reason"] for u in doc["unreachable"]],
                hovertemplate="unreachable: %{text}<extra></extra>",
            )
        )
    traces += _violation_traces(doc, geoms)
    fig = go.Figure(data=traces)
    scene, buttons = _scene_box(
        np.vstack(extent),
        np.vstack(focus) if focus else v,
        np.vstack([g.position for g in geoms]) if geoms else v,
    )
    fig.update_layout(
        title={
            "text": f"{html.escape(gear.name or 'gear')}: probe poses of the plan, gear frame "
            "(each setup's probe turned by −ω into the gear frame)",
            "font": {"size": 15},
        },
        scene=scene,
        updatemenus=[
            {
                "type": "buttons",
                "direction": "right",
                "buttons": buttons,
                "x": 0.0,
                "xanchor": "left",
                "y": 1.0,
                "yanchor": "top",
                "pad": {"l": 10, "t": 4},
                "bgcolor": "#f3f5f8",
                "font": {"size": 12},
            }
        ],
        legend={
            "title": {"text": "click to hide or show"},
            "itemsizing": "constant",
            "bgcolor": "rgba(255,255,255,0.8)",
        },
        margin={"l": 0, "r": 0, "t": 60, "b": 0},
        height=760,
        paper_bgcolor="white",
    )
    return fig


def _violation_traces(doc: dict[str, Any], geoms: list[_SetupGeometry]) -> list[Any]:
    """Poses and moves between setups that the plan's recorded verification found violating.

    A measurement's violation marks its probe pose (the laser exit, with the
    beam to the point); a ``clearance between setups`` violation marks the
    move from the setup's last pose to the next setup's first, as a straight
    line between them (the head index and table rotation happen on the way,
    retracted). Both in :data:`VIOLATION_COLOUR`, each with a legend entry.
    """
    import plotly.graph_objects as go

    rec = doc.get("verification")
    if not isinstance(rec, dict) or not isinstance(rec.get("offending"), list):
        return []
    by_order = {g.order: g for g in geoms}
    poses: dict[tuple[int, int], list[str]] = {}
    moves: dict[int, list[str]] = {}
    for r in rec["offending"]:
        if not isinstance(r, dict):
            continue
        k, j, kind = r.get("setup"), r.get("measurement"), str(r.get("kind", ""))
        if k in by_order and isinstance(j, int) and 0 <= j < len(by_order[k].rows):
            poses.setdefault((k, j), []).append(kind)
        elif kind == "clearance between setups" and k in by_order:
            moves.setdefault(k, []).append(kind)
    out: list[Any] = []
    if poses:
        keys = sorted(poses)
        probe = np.array([by_order[k].probe[j] for k, j in keys])
        point = np.array([by_order[k].position[j] for k, j in keys])
        line = _segments(probe, point)
        text = [
            f"setup {by_order[k].setup['setup']} measurement {j}: " + ", ".join(sorted(set(v)))
            for (k, j), v in sorted(poses.items())
        ]
        out.append(
            go.Scatter3d(
                x=_f32(probe[:, 0]),
                y=_f32(probe[:, 1]),
                z=_f32(probe[:, 2]),
                mode="markers",
                marker={"size": 5, "color": VIOLATION_COLOUR, "symbol": "diamond"},
                name=f"poses with violations ({len(keys)})",
                legendgroup="violations",
                text=text,
                hovertemplate="violation: %{text}<extra></extra>",
            )
        )
        out.append(
            go.Scatter3d(
                x=_f32(line[:, 0]),
                y=_f32(line[:, 1]),
                z=_f32(line[:, 2]),
                mode="lines",
                line={"color": VIOLATION_COLOUR, "width": 3},
                legendgroup="violations",
                showlegend=False,
                name="beams of poses with violations",
                hoverinfo="skip",
            )
        )
    orders = sorted(by_order)
    pairs = [(k, orders[orders.index(k) + 1]) for k in sorted(moves) if k != orders[-1]]
    if pairs:
        seg = _segments(
            np.array([by_order[a].probe[-1] for a, _ in pairs]),
            np.array([by_order[b].probe[0] for _, b in pairs]),
        )
        out.append(
            go.Scatter3d(
                x=_f32(seg[:, 0]),
                y=_f32(seg[:, 1]),
                z=_f32(seg[:, 2]),
                mode="lines",
                line={"color": VIOLATION_COLOUR, "width": 6, "dash": "dash"},
                name=f"moves between setups with violations ({len(pairs)})",
                text=[
                    f"setup {by_order[a].setup['setup']} to setup {by_order[b].setup['setup']}"
                    for a, b in pairs
                    for _ in range(3)
                ],
                hovertemplate="violation on the move %{text}<extra></extra>",
            )
        )
    return out


def _subset(points: InspectionPoints, idx) -> InspectionPoints:
    return InspectionPoints(
        *(
            getattr(points, f)[idx]
            for f in ("tooth", "flank", "section", "z", "roll", "position", "normal", "scan")
        ),
        scans=points.scans,
    )


def _beam_sample(scan: NDArray) -> NDArray[np.int64]:
    """Positions of the first, middle and last measurement of each scan."""
    out: list[int] = []
    for sc in dict.fromkeys(scan.tolist()):
        idx = np.nonzero(scan == sc)[0]
        out += sorted({int(idx[0]), int(idx[len(idx) // 2]), int(idx[-1])})
    return np.array(out, dtype=np.int64)


def _scene_box(extent: NDArray, focus: NDArray, close: NDArray) -> tuple[dict, list[dict]]:
    """Scene axes and cameras that frame the plan.

    Parameters
    ----------
    extent : ndarray, shape (m, 3)
        Everything drawn (mm); sets the axis ranges.
    focus : ndarray, shape (k, 3)
        Measured points and probe positions; the overview looks at the middle
        between them and the middle of the scene.
    close : ndarray, shape (j, 3)
        Measured points; the close-up looks at their middle.

    Returns
    -------
    scene : dict
        Plotly scene layout with the overview camera.
    buttons : list of dict
        Camera presets (overview, close-up, top view) for an update menu.

    Notes
    -----
    Plotly's camera works in the scene's normalised box, in which the data
    box spans ``aspectratio`` around the origin; a point p maps to
    ``(p - mid) / max(span)``. The overview and the close-up look from 55 deg
    elevation, turned 80 deg clockwise from the direction of the measured
    points, so that the probes stand beside the teeth rather than in front.
    """
    lo, hi = extent.min(axis=0), extent.max(axis=0)
    pad = 0.03 * (hi - lo).max()
    lo, hi = lo - pad, hi + pad
    span = hi - lo
    big = float(span.max())
    mid = 0.5 * (lo + hi)

    def norm(p: NDArray) -> NDArray:
        return (p - mid) / big

    f_mid = 0.5 * (focus.min(axis=0) + focus.max(axis=0))
    c_mid = 0.5 * (close.min(axis=0) + close.max(axis=0))
    ang = math.atan2(c_mid[1], c_mid[0]) - math.radians(80.0)
    el = math.radians(55.0)
    view = np.array([math.cos(el) * math.cos(ang), math.cos(el) * math.sin(ang), math.sin(el)])

    def camera(target: NDArray, d: float, direction: NDArray = view) -> dict[str, Any]:
        c = norm(target)
        return {
            "center": dict(zip("xyz", c.tolist(), strict=True)),
            "eye": dict(zip("xyz", (c + d * direction).tolist(), strict=True)),
            "up": {"x": 0, "y": 0, "z": 1},
        }

    over_target = 0.45 * f_mid + 0.55 * mid
    over_target[2] = mid[2]
    cams = {
        "overview": camera(over_target, 1.3),
        "close-up of the measured flanks": camera(c_mid, 0.45),
        "top view (down the table axis)": camera(
            np.array([mid[0], mid[1], mid[2]]), 1.6, np.array([0.0, -1e-3, 1.0])
        ),
    }
    axes = {}
    for j, name in enumerate("xyz"):
        axes[f"{name}axis"] = {
            "title": {"text": f"{name} (mm)" + (", table axis" if name == "z" else "")},
            "range": [float(lo[j]), float(hi[j])],
            "backgroundcolor": "#eef1f5" if name == "z" else "#f4f6f9",
            "gridcolor": "#d9dde3",
        }
    scene = {
        **axes,
        "aspectmode": "manual",
        "aspectratio": dict(zip("xyz", (span / big).tolist(), strict=True)),
        "camera": cams["overview"],
    }
    buttons = [
        {"label": label, "method": "relayout", "args": [{"scene.camera": cam}]}
        for label, cam in cams.items()
    ]
    return scene, buttons


def mesh3d(v: NDArray, t: NDArray, **style: Any):
    """A plotly ``Mesh3d`` of vertices ``v`` (n, 3) and triangles ``t`` (m, 3), in ``style``."""
    import plotly.graph_objects as go

    return go.Mesh3d(
        x=_f32(v[:, 0]),
        y=_f32(v[:, 1]),
        z=_f32(v[:, 2]),
        i=t[:, 0].astype(np.int32),
        j=t[:, 1].astype(np.int32),
        k=t[:, 2].astype(np.int32),
        **style,
    )


def scene_traces(doc: dict[str, Any], gear) -> list[Any]:
    """The plan's recorded 3D scene: fixture and clamps, and the table (hidden at first).

    Drawn from ``visibility.scene`` of an exact plan
    (:func:`gearsight.sight.scene_parts.environment_cylinders`); none for a planes
    plan or a recorded scene that does not parse.
    """
    from gearsight.errors import InputError
    from gearsight.io.scene_file import parse_scene

    rec = (doc.get("visibility") or {}).get("scene")
    if not isinstance(rec, dict):
        return []
    try:
        spec = parse_scene({"scene": rec})
    except InputError:
        return []
    return spec_traces(spec, gear)


def spec_traces(spec, gear) -> list[Any]:
    """Fixture and clamps, and the table (hidden at first), of a scene spec (``SceneSpec``)."""
    from gearsight.sight.scene_parts import environment_cylinders

    out = []
    cyl = environment_cylinders(spec, gear.face_width)
    for names, label, visible in (
        ([c.name for c in cyl if c.name != "table"], "fixture and clamps", True),
        (["table"], "rotary table", "legendonly"),
    ):
        vs, ts, nv = [], [], 0
        for c in cyl:
            if c.name in names:
                v, t = c.mesh(0.5)
                vs.append(v)
                ts.append(t + nv)
                nv += v.shape[0]
        out.append(
            mesh3d(
                np.vstack(vs),
                np.vstack(ts),
                color="#8a7f72",
                opacity=0.35,
                flatshading=True,
                name=f"{label} ({', '.join(names)}; scene '{spec.name}')",
                showlegend=True,
                visible=visible,
                hoverinfo="name",
            )
        )
    return out
