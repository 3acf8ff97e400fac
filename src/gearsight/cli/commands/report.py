"""``gearsight report PLAN -o REPORT.html``: a self-contained HTML report of a plan."""

from __future__ import annotations

import argparse
from pathlib import Path

from gearsight.errors import InputError


def cmd_report(args: argparse.Namespace) -> int:
    """Write the HTML report of a plan file.

    Parameters
    ----------
    args : argparse.Namespace
        ``plan`` (plan JSON file), ``output`` (HTML file or None: next to the
        plan with ``.html``) and ``probe`` (probe file or preset, or None for
        the plan's own probe).

    Returns
    -------
    int
        0 on success; bad input raises :class:`InputError` (exit code 2).
    """
    from gearsight.outputs.report import write_report

    out = Path(args.output) if args.output else Path(args.plan).with_suffix(".html")
    if out.suffix.lower() not in (".html", ".htm"):
        raise InputError("-o", f"the report is an HTML file (.html), not {out.name!r}")
    if out.resolve() == Path(args.plan).resolve():
        raise InputError("-o", "would overwrite the plan file")
    from gearsight.io.schema import read_json
    from gearsight.io.sweep_plan_in import is_sweep_plan

    if is_sweep_plan(read_json(args.plan, "plan")):  # a line-scan plan: stripes and sweeps
        if args.probe is not None:
            raise InputError("--probe", "a line-scan report uses the plan's own line scanner")
        from gearsight.outputs.report.sweeps import write_sweep_report

        write_sweep_report(args.plan, out)
        return 0
    probe = None
    if args.probe is not None:
        from gearsight.io.files import load_probe

        probe = load_probe(args.probe)
    write_report(args.plan, out, probe)
    return 0


def register(subparsers) -> None:
    """Add the ``report`` subcommand.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        The ``gearsight`` command's subparsers.
    """
    s = subparsers.add_parser(
        "report",
        help="self-contained HTML report of a plan: 3D view, windows, times, comparison",
        description=(
            "Write one HTML file (plotly, no network needed) showing the gear, the probe poses "
            "and the measured points in 3D, the table-angle windows of every head index "
            "position used, the time breakdown, the comparison with the paper's method and "
            "the unreachable points."
        ),
    )
    s.add_argument("plan", help="plan JSON file written by 'gearsight plan'")
    s.add_argument("-o", "--output", help="HTML file (default: the plan file with .html)")
    s.add_argument(
        "--probe",
        help="probe TOML file or preset for the windows (default: the probe recorded in the plan)",
    )
    s.set_defaults(func=cmd_report)
