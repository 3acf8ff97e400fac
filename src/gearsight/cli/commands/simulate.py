"""``gearsight simulate``: what the PLT probe reports when a plan meets a deviated gear."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def register(subparsers) -> None:
    """Add the ``simulate`` subcommand."""
    s = subparsers.add_parser(
        "simulate",
        help="simulate a plan's measurements of a gear with known deviations (CSV)",
        description=(
            "Intersect every planned laser beam with the deviated flank and report the "
            "measured point in machine coordinates, with the probe error model of the "
            "deviations file. Formats: docs/evaluation.md. A line-scan plan gives the point "
            "cloud of its sweeps (docs/formats.md, 'Line-scan cloud CSV')."
        ),
    )
    s.add_argument("plan", help="plan JSON file (gearsight plan -o PLAN.json)")
    s.add_argument("--deviations", required=True, help="deviations TOML file (docs/evaluation.md)")
    s.add_argument("--seed", type=int, default=0, help="seed of the probe noise (default 0)")
    s.add_argument(
        "--no-probe-error",
        action="store_true",
        help="ignore the [probe_error] table: an error-free probe",
    )
    s.add_argument(
        "--helix-scans",
        type=int,
        default=0,
        metavar="N",
        help="also write an N-point axial helix scan of every measured tooth flank (default 0)",
    )
    s.add_argument(
        "--line-noise",
        type=float,
        default=None,
        metavar="UM",
        help="line-scan plans: line-to-line noise, one sigma along the rays (um; default 0.3, "
        "assumed; --no-probe-error sets it to 0)",
    )
    s.add_argument(
        "-o",
        "--output",
        help="measured-points CSV file (a line-scan plan: the cloud CSV); stdout if omitted",
    )
    s.add_argument(
        "--dmis-output",
        metavar="F",
        help="also write the DMIS results (.dmo) of the plan's program run: its alignment, "
        "then every point in the aligned part frame (docs/dmis.md); the CSV is then the "
        "same aligned run",
    )
    s.add_argument(
        "--gear-rotation",
        type=float,
        default=0.0,
        metavar="DEG",
        help="with --dmis-output: the gear's turn on the table (deg, counter-clockwise), "
        "which the program's alignment recovers (default 0)",
    )
    s.set_defaults(func=cmd_simulate)


def cmd_simulate(args: argparse.Namespace) -> int:
    """Run ``gearsight simulate``."""
    from gearsight.errors import InputError
    from gearsight.io.output import atomic_write
    from gearsight.jobs.measurement import simulate_plan

    if args.output is not None and Path(args.output).suffix.lower() != ".csv":
        raise InputError("-o", f"simulate writes CSV; give a .csv file name, not {args.output!r}")
    from gearsight.io.schema import read_json
    from gearsight.io.sweep_plan_in import is_sweep_plan

    if is_sweep_plan(read_json(args.plan, "plan")):
        return _simulate_sweeps(args)
    if args.line_noise is not None:
        raise InputError("--line-noise", "is for line-scan plans only")
    if args.helix_scans < 0 or args.helix_scans in (1, 2):
        raise InputError("--helix-scans", f"must be 0 or at least 3, got {args.helix_scans}")
    if args.dmis_output is not None:
        from gearsight.io.dmis_results import DMIS_RESULTS_EXTENSIONS, is_dmis_results
        from gearsight.jobs.measurement import simulate_program

        if not is_dmis_results(args.dmis_output):
            raise InputError(
                "--dmis-output", f"give a {' or '.join(DMIS_RESULTS_EXTENSIONS)} file name"
            )
        if args.helix_scans:
            raise InputError(
                "--helix-scans", "the DMIS program has no helix scans: leave out --dmis-output"
            )
        text, dmis, _ = simulate_program(
            args.plan, args.deviations, args.seed, not args.no_probe_error, args.gear_rotation
        )
        atomic_write(args.dmis_output, dmis)
    elif args.gear_rotation != 0.0:
        raise InputError("--gear-rotation", "needs --dmis-output (the program's alignment)")
    else:
        text = simulate_plan(
            args.plan,
            args.deviations,
            seed=args.seed,
            probe_error=not args.no_probe_error,
            helix_scans=args.helix_scans,
        )
    if args.output is None:
        sys.stdout.write(text)
    else:
        atomic_write(args.output, text)
    return 0


def _simulate_sweeps(args: argparse.Namespace) -> int:
    """``gearsight simulate`` on a line-scan plan: the cloud CSV (``docs/formats.md``)."""
    from gearsight.errors import InputError
    from gearsight.io.output import atomic_write
    from gearsight.jobs.line_measurement import simulate_sweep_plan

    for opt, bad in (
        ("--dmis-output", args.dmis_output is not None),
        ("--helix-scans", args.helix_scans != 0),
        ("--gear-rotation", args.gear_rotation != 0.0),
    ):
        if bad:
            raise InputError(opt, "is for point-laser plans; a line-scan plan gives a cloud")
    sigma = None if args.line_noise is None else args.line_noise * 1e-3
    text, cloud, doc = simulate_sweep_plan(
        args.plan, args.deviations, args.seed, not args.no_probe_error, sigma
    )
    if args.output is None:
        sys.stdout.write(text)
    else:
        atomic_write(args.output, text)
        print(
            f"wrote {args.output}: {len(cloud)} points from {len(doc['sweeps'])} sweep(s), "
            f"{sum(s['lines'] for s in doc['sweeps'])} lines",
            file=sys.stderr,
        )
    return 0
