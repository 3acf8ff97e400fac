"""``gearsight export``: write a plan file as a DMIS part program (``docs/dmis.md``).

``gearsight export plan.json --dmis out.dms`` reads the plan with
:func:`gearsight.io.plan_in.load_plan`, renders it with
:func:`gearsight.outputs.dmis.build_program`, checks the result with
:func:`gearsight.outputs.dmis.check_syntax` and writes it atomically. Bad input ends
in one line ``gearsight: error: FIELD: REASON`` and exit code 2, with no file
written. A plan with unreachable points is exported (they are listed as
comments), and the exit code is 3 unless ``--allow-partial`` is given, as for
``gearsight plan``. A plan whose recorded verification (a planes plan's,
``docs/formats.md``) found violations is refused with their count and kinds,
unless ``--allow-violations`` is given
(:func:`gearsight.jobs.verify.refuse_failed`).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from pathlib import Path

#: Exit code of an exported plan that leaves points unmeasured (as ``gearsight plan``).
EXIT_INCOMPLETE = 3


def _distance(text: str, field: str) -> float:
    """A distance option in mm: a finite number >= 0."""
    from gearsight.errors import InputError

    try:
        v = float(text)
    except ValueError:
        raise InputError(field, f"{text!r} is not a number (mm)") from None
    from gearsight.io.schema import MAX_COORD_MM

    if not math.isfinite(v) or v < 0 or v > MAX_COORD_MM:
        raise InputError(
            field, f"must be a finite distance >= 0 mm and <= {MAX_COORD_MM:g} mm, got {text!r}"
        )
    return v


def _passes(text: str | None) -> int:
    """``--alignment-passes``: an integer from 0 to the writer's maximum."""
    from gearsight.errors import InputError
    from gearsight.metrology.alignment import ALIGNMENT_PASSES

    if text is None:
        return ALIGNMENT_PASSES
    try:
        return int(text)
    except ValueError:
        raise InputError("--alignment-passes", f"must be an integer, got {text!r}") from None


def cmd_export(args: argparse.Namespace) -> int:
    """Write the DMIS program of a plan file; return the exit code."""
    from gearsight.errors import InputError
    from gearsight.io.output import atomic_write
    from gearsight.io.plan_in import load_plan
    from gearsight.jobs.verify import refuse_failed
    from gearsight.outputs.dmis import (
        DMIS_EXTENSIONS,
        ExportOptions,
        build_program,
        check_syntax,
        get_dialect,
    )

    if not args.dmis and not args.qif:
        raise InputError(
            "--dmis", "export needs an output file: --dmis FILE.dms and/or --qif FILE.qif"
        )
    if args.qif and not args.qif.lower().endswith(".qif"):
        raise InputError("--qif", f"give a .qif file name, not {args.qif!r}")
    from gearsight.io.schema import read_json
    from gearsight.io.sweep_plan_in import is_sweep_plan

    if is_sweep_plan(read_json(args.plan, "plan")):
        return _export_sweeps(args)
    if not args.dmis:
        from gearsight.outputs.qif import qif_plan

        atomic_write(args.qif, qif_plan(load_plan(args.plan)))
        print(f"wrote {args.qif}")
        return 0
    suffix = Path(args.dmis).suffix
    if suffix.lower() not in DMIS_EXTENSIONS:
        raise InputError(
            "--dmis",
            f"unsupported extension {suffix or '(none)'!r} of {args.dmis}; "
            f"use {', '.join(DMIS_EXTENSIONS)}",
        )
    dialect = get_dialect(args.dialect)
    if args.table_sign is not None:
        dialect = dataclasses.replace(dialect, table_sign=1 if args.table_sign == "ccw" else -1)
    doc = load_plan(args.plan)
    refuse_failed(doc, args.allow_violations)
    options = ExportOptions(
        approach_mm=_distance(args.approach, "--approach"),
        retract_mm=_distance(args.retract, "--retract"),
        clearance_mm=_distance(
            args.clearance
            if args.clearance is not None
            else str(doc.get("settings", {}).get("clearance_mm", 10.0)),
            "--clearance",
        ),
        alignment_passes=_passes(args.alignment_passes),
    )
    program = build_program(doc, dialect, options)
    problems = check_syntax(program.text, dialect)
    if problems:  # a writer bug, not a user mistake: never write such a program
        raise RuntimeError("the DMIS writer produced an invalid program: " + problems[0])
    atomic_write(args.dmis, program.text)
    if args.qif:
        from gearsight.outputs.qif import qif_plan

        atomic_write(args.qif, qif_plan(doc))
    print(
        f"wrote {args.dmis}: {program.lines} lines, {program.size} bytes; "
        f"{program.measurements} points, {program.sensors} sensor(s), "
        f"{program.table_moves} table move(s), dialect {dialect.name}"
    )
    rec = doc.get("verification")
    if (doc.get("visibility") or {}).get("mode") != "exact" and not (
        isinstance(rec, dict) and rec.get("violations") == 0
    ):
        print(
            "gearsight: note: this plan was made with the paper's collision planes and "
            + (
                f"failed verify with {rec.get('violations')} violation(s) (exported because "
                "of --allow-violations)"
                if isinstance(rec, dict)
                else "records no verification: run gearsight verify on it"
            )
            + "; plan with --visibility exact before running the program on a CMM",
            file=sys.stderr,
        )
    if program.unreachable:
        print(
            f"gearsight: plan incomplete: {program.unreachable} point(s) unreachable "
            "are not in the program (listed as comments)",
            file=sys.stderr,
        )
        if not args.allow_partial:
            return EXIT_INCOMPLETE
    return 0


def _export_sweeps(args: argparse.Namespace) -> int:
    """``gearsight export`` of a line-scan plan: the sweep program (``docs/dmis.md``)."""
    from gearsight.errors import InputError
    from gearsight.io.files import load_sensor
    from gearsight.io.output import atomic_write
    from gearsight.io.scene_file import load_scene
    from gearsight.io.sweep_plan_in import load_plan_gear, load_sweep_plan
    from gearsight.outputs.dmis import DMIS_EXTENSIONS, get_dialect
    from gearsight.outputs.dmis.sweeps import (
        SweepExportOptions,
        build_sweep_program,
        check_sweep_syntax,
    )
    from gearsight.sight.line_sensor import LineSensor

    if args.dmis:
        suffix = Path(args.dmis).suffix
        if suffix.lower() not in DMIS_EXTENSIONS:
            raise InputError(
                "--dmis", f"unsupported extension {suffix or '(none)'!r} of {args.dmis}; "
                f"use {', '.join(DMIS_EXTENSIONS)}",
            )  # fmt: skip
    passes = _passes(args.alignment_passes) if args.alignment_passes is not None else 0
    if passes != 0:
        raise InputError(
            "--alignment-passes", "a line-scan program has no alignment block: give 0 or leave "
            "it out (align the gear with a point program first)",
        )  # fmt: skip
    dialect = get_dialect(args.dialect)
    if args.table_sign is not None:
        dialect = dataclasses.replace(dialect, table_sign=1 if args.table_sign == "ccw" else -1)
    doc = load_sweep_plan(args.plan)

    def scene_retract(name: str) -> float:
        return float(load_scene(name).check.retract)

    gf = load_plan_gear(doc, args.plan)
    sensor = load_sensor(doc["probe"])
    if not isinstance(sensor, LineSensor):
        raise InputError("probe", f"{doc['probe']!r} of the plan is not a line scanner")
    options = SweepExportOptions(
        approach_mm=_distance(args.approach, "--approach"),
        retract_mm=_distance(args.retract, "--retract"),
        clearance_mm=_distance(
            args.clearance if args.clearance is not None else str(scene_retract(doc["scene"])),
            "--clearance",
        ),
    )  # fmt: skip
    texts = []
    if args.dmis:
        program = build_sweep_program(doc, sensor, dialect, options, gf.gear)
        problems = check_sweep_syntax(program.text)
        if problems:  # a writer bug, not a user mistake: never write such a program
            raise RuntimeError("the DMIS writer produced an invalid program: " + problems[0])
        texts.append((args.dmis, program.text))
    if args.qif:
        from gearsight.outputs.qif_sweeps import qif_sweep_plan

        texts.append((args.qif, qif_sweep_plan(doc, sensor, gf.gear)))
    for path, text in texts:
        atomic_write(path, text)
    if args.dmis:
        print(
            f"wrote {args.dmis}: {program.lines} lines, {program.size} bytes; "
            f"{program.sweeps} sweeps, {program.sensors} sensor(s), "
            f"{program.table_moves} table move(s), dialect {dialect.name}"
        )
    if args.qif:
        print(f"wrote {args.qif}")
    if doc.get("unreachable"):
        print(
            f"gearsight: plan incomplete: {len(doc['unreachable'])} flank(s) unreachable are "
            "not in the program (listed as comments)",
            file=sys.stderr,
        )
        if not args.allow_partial:
            return EXIT_INCOMPLETE
    return 0


def register(subparsers) -> None:
    """Add the ``export`` subcommand to the ``gearsight`` parser."""
    from gearsight.outputs.dmis import DIALECTS

    s = subparsers.add_parser(
        "export",
        help="write a plan file as a DMIS part program and/or a QIF 3.0 plan",
        description="Write a plan file (gearsight plan -o) as a DMIS 5.x program (docs/dmis.md) "
        "and/or a QIF 3.0 plan (docs/qif.md).",
    )
    s.add_argument("plan", help="plan JSON file written by gearsight plan")
    s.add_argument("--dmis", metavar="FILE", help="DMIS program to write (.dms, .dmi or .dmis)")
    s.add_argument("--qif", metavar="FILE", help="QIF 3.0 plan to write (.qif, docs/qif.md)")
    s.add_argument(
        "--dialect",
        default="default",
        help=f"statement forms and conventions: {', '.join(DIALECTS)} (default: default)",
    )
    s.add_argument(
        "--approach", default="2", metavar="MM", help="SNSET/APPRCH distance (mm, default 2)"
    )
    s.add_argument(
        "--retract", default="2", metavar="MM", help="SNSET/RETRCT distance (mm, default 2)"
    )
    s.add_argument(
        "--clearance",
        default=None,
        metavar="MM",
        help="GOTO distance along the beam around each profile, and SNSET/CLRSRF "
        "(mm, default: the plan's clearance, else 10)",
    )
    s.add_argument(
        "--alignment-passes",
        default=None,
        metavar="N",
        help="passes of the alignment block that locates tooth 1 (0: none, the gear must sit "
        "aligned; default 18)",
    )
    s.add_argument(
        "--table-sign",
        choices=("ccw", "cw"),
        default=None,
        help="positive sense of the controller's table angle seen from above: ccw "
        "(counter-clockwise) or cw (default: the dialect's, ccw)",
    )
    s.add_argument(
        "--allow-partial",
        action="store_true",
        help="exit 0 even when the plan leaves points unreachable",
    )
    s.add_argument(
        "--allow-violations",
        action="store_true",
        help="export a plan whose recorded verification found violations (a planes plan "
        "that gearsight verify fails): the program may drive the probe into the set-up",
    )
    s.set_defaults(func=cmd_export)
