"""An independent check of a line-scanner plan document (``gearsight verify``).

The checker shares no code with the sweep planner (:mod:`gearsight.planning.sweeps`):
it reads the gear, the sensor and the scene the document names, rebuilds
every line of every sweep from the document's numbers with the sweep
kinematics written out here (``docs/line-scanner.md``),

    z_l = z_0 + l (z_1 - z_0) / (L - 1),  omega_l = omega_0 - k (z_l - z_0),
    E_l = E_0 + (z_l - z_0) e_z,

measures each line with the stripe windows of :mod:`gearsight.sight.stripe`
(the physics the planner uses too, tested against a per-ray brute force),
and counts as violations: each empty cell of the density grid of a flank's
evaluation area, each line whose sensor body fails the clearance, each
sweep faster than its line spacing allows at the line rate, each line
spacing above the cell height, and each flank of the selection that is
neither swept nor listed unreachable. The selection is the document's
``flanks`` (what ``plan`` was asked for, ``--teeth`` and ``--flanks``
included), or the gear file's ``[points]`` in a document without one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gearsight.errors import InputError
from gearsight.geometry.frames import rotate_z
from gearsight.geometry.points import inspection_points
from gearsight.io.files import load_sensor
from gearsight.io.scene_file import load_scene
from gearsight.io.sweep_plan_in import load_plan_gear
from gearsight.sight.line_sensor import LineSensor
from gearsight.sight.scene import Scene
from gearsight.sight.stripe import measure_stripes


@dataclass
class SweepCheck:
    """The result: violations (one line each) and the covered share of each flank's cells."""

    violations: list[str] = field(default_factory=list)
    coverage: dict[tuple[int, int], float] = field(default_factory=dict)
    lines: int = 0
    points: int = 0


def _grid(lengths, z, rb, area, cell_arc, cell_z):
    """Occupied cells of equal-sized cells no larger than cell_arc x cell_z (written anew here)."""
    (l0, l1), (z0, z1) = area
    s = np.asarray(lengths) ** 2 / (2.0 * rb)
    s0, s1 = l0 * l0 / (2.0 * rb), l1 * l1 / (2.0 * rb)
    n_s = max(1, math.ceil((s1 - s0) / cell_arc - 1e-9))
    n_z = max(1, math.ceil((z1 - z0) / cell_z - 1e-9))
    keep = (lengths >= l0) & (lengths <= l1) & (z >= z0) & (z <= z1)
    i = np.clip(((s[keep] - s0) * n_s / (s1 - s0)).astype(int), 0, n_s - 1)
    j = np.clip(((z[keep] - z0) * n_z / (z1 - z0)).astype(int), 0, n_z - 1)
    occ = np.zeros((n_s, n_z), dtype=bool)
    occ[i, j] = True
    return occ


def verify_sweeps(doc: dict, plan_path: str | Path | None = None) -> SweepCheck:
    """Check a line-scanner plan document; see the module docstring.

    ``plan_path`` is the file the document was read from: the gear file is
    found relative to its folder first and checked against the recorded
    SHA-256 (:func:`gearsight.io.sweep_plan_in.load_plan_gear`).

    Raises
    ------
    InputError
        When the document's probe is not a line scanner, or a field is missing
        or of the wrong type.
    """
    try:
        return _verify(doc, plan_path)
    except InputError:  # already one line naming its field (a ValueError too)
        raise
    except (KeyError, TypeError, ValueError, IndexError) as e:
        raise InputError("plan", f"not a valid line-scan plan: {type(e).__name__}: {e}") from None


def _verify(doc: dict, plan_path) -> SweepCheck:
    gf = load_plan_gear(doc, plan_path)
    g = gf.gear
    sensor = load_sensor(doc["probe"])
    if not isinstance(sensor, LineSensor):
        raise InputError("probe", f"{doc['probe']!r} is not a line scanner ([sensor] kind)")
    scene = Scene(g, sensor.probe, sensor.scene_spec(load_scene(doc["scene"])))
    out = SweepCheck()
    dens = doc["density"]
    area = (tuple(doc["area"]["roll_length_mm"]), tuple(doc["area"]["z_mm"]))
    rb = g.base_radius
    k = math.tan(g.helix_angle) / (0.5 * g.reference_diameter)
    occupied: dict[tuple[int, int], np.ndarray] = {}
    for n, sw in enumerate(doc["sweeps"]):
        tooth, side = int(sw["tooth"]), 1 if sw["flank"] == "right" else -1
        z_a, z_b, lines = sw["z_start_mm"], sw["z_end_mm"], int(sw["lines"])
        z = z_a + (z_b - z_a) * np.arange(lines) / (lines - 1)
        omega = math.radians(sw["omega_start_deg"]) - k * (z - z_a)
        e_m = np.asarray(sw["emitter_start_mm"])[None, :] + np.outer(z - z_a, [0.0, 0.0, 1.0])
        a_m, o_m = np.asarray(sw["a"], dtype=float), np.asarray(sw["o"], dtype=float)
        m = measure_stripes(
            scene,
            sensor,
            rotate_z(e_m, -omega),
            rotate_z(a_m, -omega),
            rotate_z(o_m, -omega),
            tooth,
            side,
        )
        out.lines += lines
        out.points += int(m.measured.sum())
        where = f"sweep {n + 1} (tooth {tooth} {sw['flank']})"
        for bad in np.nonzero(~m.body_clear)[0]:
            out.violations.append(f"{where}: line {bad + 1}: the sensor body fails the clearance")
        step = abs(z_b - z_a) / (lines - 1)
        if step > dens["cell_z_mm"] * (1 + 1e-12):
            out.violations.append(
                f"{where}: lines {step:.4f} mm apart, more than the cell height "
                f"{dens['cell_z_mm']:g} mm"
            )
        if sw["speed_mm_s"] > step * sensor.line_rate * (1 + 1e-12):
            out.violations.append(
                f"{where}: {sw['speed_mm_s']:.4g} mm/s is faster than {step:.4g} mm x "
                f"{sensor.line_rate:g} Hz"
            )
        occ = _grid(
            rb * m.roll[m.measured],
            m.z[m.measured],
            rb,
            area,
            dens["cell_arc_mm"],
            dens["cell_z_mm"],
        )
        key = (tooth, side)
        occupied[key] = occ if key not in occupied else occupied[key] | occ
    if "flanks" in doc:  # the selection planned (the command line may override [points])
        wanted = {(int(u["tooth"]), 1 if u["flank"] == "right" else -1) for u in doc["flanks"]}
    else:
        pts = inspection_points(g, gf.points)
        wanted = {(int(t), int(f)) for t, f in zip(pts.tooth, pts.flank, strict=True)}
    listed = {(int(u["tooth"]), 1 if u["flank"] == "right" else -1) for u in doc["unreachable"]}
    for key in sorted(wanted, key=lambda x: (x[0], -x[1])):
        name = f"tooth {key[0]} {'right' if key[1] > 0 else 'left'}"
        if key in occupied:
            occ = occupied[key]
            out.coverage[key] = float(occ.mean())
            for i, j in np.argwhere(~occ):
                out.violations.append(f"{name}: cell ({i}, {j}) of the evaluation area is empty")
        elif key not in listed:
            out.violations.append(f"{name}: neither swept nor listed unreachable")
    return out
