"""``gearsight verify``: an independent check of a plan file in the 3D scene.

The checks are :mod:`gearsight.jobs.verify`'s. Exit codes: 0 when nothing is
violated, 1 with violations (each printed on one line), 2 for bad input.
"""

from __future__ import annotations

import argparse
import math
import sys
from typing import TextIO

EXIT_VIOLATIONS = 1


def register(subparsers) -> None:
    """Add the ``verify`` subcommand."""
    s = subparsers.add_parser(
        "verify",
        help="check a plan file in 3D: geometry, region, line of sight, clearance, coverage",
        description=(
            "Independently re-check every measurement of a plan file against the 3D scene "
            "(docs/exact-3d.md). Exit 0 when nothing is violated, 1 with violations, "
            "2 for bad input."
        ),
    )
    s.add_argument("plan", help="plan JSON file (gearsight plan -o PLAN.json)")
    s.add_argument(
        "--probe",
        help="probe TOML file or preset (default: the parameters recorded in the plan)",
    )
    s.add_argument(
        "--scene",
        help="scene TOML file or preset (default: the plan's recorded scene, else 'default')",
    )
    s.add_argument(
        "--body-clearance",
        type=float,
        metavar="MM",
        help="least distance of probe body and head to gear, fixture and table (mm)",
    )
    s.add_argument(
        "--clearance",
        type=float,
        metavar="MM",
        help="GOTO distance along the beam before and after each profile and setup, where "
        "the moves between setups start (mm; as exported with gearsight export --clearance; "
        "default: the plan's, else 10)",
    )
    s.add_argument(
        "--approach",
        type=float,
        metavar="MM",
        help="SNSET/APPRCH distance of the DMIS program checked (mm; as gearsight export "
        "--approach; default 2)",
    )
    s.add_argument(
        "--retract",
        type=float,
        metavar="MM",
        help="SNSET/RETRCT distance of the DMIS program checked (mm; as gearsight export "
        "--retract; default 2)",
    )
    s.add_argument(
        "--perturb",
        action="store_true",
        help="also re-check under table-angle, head and gear-placement errors; "
        "report the worst case",
    )
    s.add_argument(
        "--perturb-table",
        type=float,
        metavar="DEG",
        help="table-angle error for --perturb (deg; default: the plan's table margin)",
    )
    s.add_argument(
        "--perturb-head",
        type=float,
        metavar="DEG",
        help="head (a, o) error for --perturb (deg; default 0.01)",
    )
    s.add_argument(
        "--perturb-runout",
        type=float,
        metavar="MM",
        help="radial offset of the gear for --perturb (mm; default 0.02)",
    )
    s.add_argument(
        "--beam-radius",
        type=float,
        metavar="MM",
        help="prove the laser beam clear as a cylinder of this radius (mm; default: the "
        "plan's, else 0.2; 0: a line)",
    )
    s.add_argument(
        "--aperture-radius",
        type=float,
        metavar="MM",
        help="prove the cone from the spot to a receiver lens of this radius clear (mm; "
        "default: the plan's, else 2; 0: a line)",
    )
    s.set_defaults(func=cmd_verify)


def cmd_verify(args: argparse.Namespace, out: TextIO | None = None) -> int:
    """Run ``gearsight verify``: print every violation; exit 0 only when there are none."""
    from gearsight.io.plan_in import load_plan
    from gearsight.jobs.perturb import perturb_bounds, worst_case
    from gearsight.jobs.verify import verify_plan

    out = out or sys.stdout
    from gearsight.io.schema import read_json
    from gearsight.jobs.sweep_plan import FORMAT as LINE_FORMAT

    raw = read_json(args.plan, "plan")
    if isinstance(raw, dict) and raw.get("format") == LINE_FORMAT:
        from gearsight.jobs.verify_sweeps import verify_sweeps

        check = verify_sweeps(raw, args.plan)
        for line in check.violations:
            print(line, file=out)
        print(
            f"gearsight verify: line-scan plan, {len(raw['sweeps'])} sweep(s), {check.lines} "
            f"line(s), {check.points} measured point(s), {len(raw['unreachable'])} flank(s) "
            f"unreachable: {len(check.violations)} violation(s)",
            file=out,
        )
        return EXIT_VIOLATIONS if check.violations else 0
    doc = load_plan(args.plan)
    from gearsight.sight.thick_sight import thick_from_options

    bounds = perturb_bounds(args) if getattr(args, "perturb", False) else None
    thick = thick_from_options(
        getattr(args, "beam_radius", None), getattr(args, "aperture_radius", None)
    )
    if thick is not None:  # an option given: the other radius is the plan's
        from gearsight.sight.thick_sight import thick_for_plan

        rec = thick_for_plan(doc)
        thick = thick_from_options(
            getattr(args, "beam_radius", None), getattr(args, "aperture_radius", None), rec
        )
    violations, v = verify_plan(
        doc,
        args.probe,
        args.scene,
        args.body_clearance,
        getattr(args, "clearance", None),
        perturb=bounds,
        thick=thick,
        approach_mm=getattr(args, "approach", None),
        retract_mm=getattr(args, "retract", None),
    )
    for line in v.notes:
        print(f"note: {line}", file=out)
    for line in violations:
        print(line, file=out)
    for c in v.perturbation:
        print(
            f"perturbed: {c.name}: {len(c.violations)} violation(s), least region margin "
            f"{math.degrees(c.least_region_margin):.3f} deg",
            file=out,
        )
    if v.perturbation:
        w = worst_case(v.perturbation)
        print(f"perturbed: worst case: {w.name} ({len(w.violations)} violation(s))", file=out)
    spec = v.scene.spec.check
    print(
        f"gearsight verify: {len(v.rows)} measurement(s) in {len(doc['setups'])} setup(s), "
        f"clearance {spec.clearance:g} mm, DMIS GOTO {v.dmis[2]:g} mm, approach "
        f"{v.dmis[0]:g} mm, retract {v.dmis[1]:g} mm: "
        f"{len(violations)} violation(s)",
        file=out,
    )
    return EXIT_VIOLATIONS if violations else 0
