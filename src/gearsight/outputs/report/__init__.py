"""A self-contained HTML report of an inspection plan (issue 5).

The report is one HTML file that opens straight from disk, with no network:
plotly.js is inlined once (``include_plotlyjs=True``) and every figure's data
are embedded. It shows

* a 3D view of the gear (every tooth, from :func:`gearsight.geometry.flank.flank_surface`;
  the inspected flanks highlighted; the tip and root outline of both faces),
  the probe of every setup (a schematic body, the beam and the receiver's line
  of sight), the beams to the measured points and the points coloured by setup;
* the table-angle windows versus roll angle for every head index position the
  plan uses, with the chosen table angles (Figs 14-15 of Smith & Zheng 2001),
  recomputed from the gear and probe recorded in the plan;
* the time breakdown and counts, the comparison with the other planning
  method (the plan's ``comparison``), the setups, and the unreachable points
  with their reasons.

Lengths are in mm and angles in rad inside; the report shows degrees next to
radians where a person reads them. The output is deterministic: every plot has
a fixed div id and nothing depends on the clock.

The package's modules, in the order of the data flow:

* :mod:`~gearsight.outputs.report.data`: the plan rebuilt and checked (:func:`prepare`);
* :mod:`~gearsight.outputs.report.meshes`: gear and probe geometry of the 3D view;
* :mod:`~gearsight.outputs.report.setups`: setups' colours, labels and gear-frame poses;
* :mod:`~gearsight.outputs.report.figure3d`: the 3D view;
* :mod:`~gearsight.outputs.report.windows_figure`: the windows figures;
* :mod:`~gearsight.outputs.report.times`: the time breakdown;
* :mod:`~gearsight.outputs.report.page`: the HTML page and :func:`write_report`;
* :mod:`~gearsight.outputs.report.sweeps`: the report of a line-scan plan (stripes,
  sweeps and a sweep table), :func:`~gearsight.outputs.report.sweeps.write_sweep_report`.
"""

from gearsight.outputs.report.data import (
    POSITION_TOLERANCE_MM,
    ReportData,
    plan_windows,
    points_from_plan,
    prepare,
)
from gearsight.outputs.report.figure3d import figure_3d
from gearsight.outputs.report.meshes import (
    BODY_HEIGHT_MM,
    BODY_MARGIN_MM,
    flank_patches,
    gear_mesh,
    gear_outline,
    probe_body,
)
from gearsight.outputs.report.page import render_html, write_report
from gearsight.outputs.report.setups import (
    MAX_LEGEND_SETUPS,
    VIOLATION_COLOUR,
    setup_colours,
    setup_geometry,
)
from gearsight.outputs.report.times import figure_times
from gearsight.outputs.report.windows_figure import WINDOW_TOLERANCE, figure_windows

__all__ = [
    "BODY_HEIGHT_MM",
    "BODY_MARGIN_MM",
    "MAX_LEGEND_SETUPS",
    "POSITION_TOLERANCE_MM",
    "VIOLATION_COLOUR",
    "WINDOW_TOLERANCE",
    "ReportData",
    "figure_3d",
    "figure_times",
    "figure_windows",
    "flank_patches",
    "gear_mesh",
    "gear_outline",
    "plan_windows",
    "points_from_plan",
    "prepare",
    "probe_body",
    "render_html",
    "setup_colours",
    "setup_geometry",
    "write_report",
]
