"""``gearsight evaluate``: measured points to ISO 1328-1 deviations and accuracy classes."""

from __future__ import annotations

import argparse
import math
import sys


def register(subparsers) -> None:
    """Add the ``evaluate`` subcommand."""
    s = subparsers.add_parser(
        "evaluate",
        help="evaluate measured points to ISO 1328-1 deviations and accuracy classes",
        description=(
            "Assign measured points to flanks, compute their deviations and evaluate "
            "profile, helix, pitch and runout to ISO 1328-1 (2013 or 1995). Definitions, the CSV "
            "import format and the output: docs/evaluation.md."
        ),
    )
    s.add_argument("gear", help="gear TOML file")
    s.add_argument(
        "measured",
        help="measured-points CSV file, DMIS results (.dmo, docs/dmis.md), or a line-scan "
        "cloud CSV (gearsight simulate on a line-scan plan; docs/formats.md)",
    )
    s.add_argument(
        "--active-range",
        metavar="D1,D2",
        help="active profile as diameters (mm), start and tip end; the base of the default "
        "L_alpha (default: the gear file's [points] profile range)",
    )
    s.add_argument(
        "--profile-range",
        metavar="D1,D2",
        help="profile evaluation range L_alpha as diameters (mm) (default: from point E "
        "towards the tip, 95 %% of the active length (2013) or 92 %% (1995))",
    )
    s.add_argument(
        "--helix-range",
        metavar="Z1,Z2",
        help="helix evaluation range L_beta as z (mm) (default: the face width less 5 %% or "
        "one module at each end, whichever is smaller)",
    )
    s.add_argument(
        "--helix-diameter",
        type=float,
        metavar="D",
        help="diameter of the helix traces (mm) (default: the middle of L_alpha)",
    )
    s.add_argument(
        "--pitch-diameter",
        type=float,
        metavar="D",
        help="diameter of pitch and runout (mm) (default: the reference diameter)",
    )
    s.add_argument(
        "--profile-filter",
        type=float,
        metavar="MM",
        help="Gaussian low-pass cutoff of the profile traces, mm of roll length (default: off)",
    )
    s.add_argument(
        "--helix-filter",
        type=float,
        metavar="MM",
        help="Gaussian low-pass cutoff of the helix traces, mm of z (default: off)",
    )
    s.add_argument(
        "--outlier-distance",
        type=float,
        default=0.1,
        metavar="MM",
        help="points farther from every flank are outliers (default 0.1 mm)",
    )
    s.add_argument(
        "--max-outlier-share",
        type=float,
        default=0.1,
        metavar="F",
        help="refuse the data when more than this share are outliers (default 0.1)",
    )
    s.add_argument(
        "--section-tolerance",
        type=float,
        default=0.05,
        metavar="MM",
        help="points whose z differ by less belong to one section (default 0.05 mm)",
    )
    s.add_argument(
        "--tolerance-basis",
        choices=("range", "value"),
        default="range",
        help="tolerance formulae on the ISO ranges' geometric means (default) or on the "
        "gear's own m, d, b",
    )
    s.add_argument(
        "--edition",
        choices=("2013", "1995"),
        default="2013",
        help="ISO 1328-1 edition: its classes, tolerances and default L_alpha (default 2013)",
    )
    s.add_argument("--report", metavar="HTML", help="self-contained HTML report with charts")
    s.add_argument("-o", "--output", help="evaluation JSON file; stdout if omitted")
    s.add_argument("--qif", metavar="FILE", help="QIF 3.0 results file (.qif, docs/qif.md)")
    s.set_defaults(func=cmd_evaluate)


def _pair(text: str | None, option: str) -> tuple[float, float] | None:
    from gearsight.errors import InputError

    if text is None:
        return None
    try:
        a, b = (float(v) for v in text.replace(";", ",").split(","))
    except ValueError:
        raise InputError(option, f"{text!r} must be two comma-separated numbers") from None
    if not (math.isfinite(a) and math.isfinite(b)):
        raise InputError(option, f"{text!r} must be finite numbers")
    if not b > a:
        raise InputError(option, f"{text!r}: the second value must exceed the first")
    return a, b


def _positive(value: float | None, option: str, allow_none: bool = True) -> float | None:
    from gearsight.errors import InputError

    if value is None and allow_none:
        return None
    if value is None or not math.isfinite(value) or value <= 0:
        raise InputError(option, f"must be a positive number, got {value!r}")
    return value


def options_from_args(args: argparse.Namespace, gear):
    """Build :class:`gearsight.metrology.options.EvaluationOptions` from the command line."""
    from gearsight.errors import InputError
    from gearsight.metrology.deviations import roll_length_at_diameter
    from gearsight.metrology.options import EvaluationOptions

    lo_d = max(gear.base_diameter, gear.root_diameter)

    def diameters(text, option):
        pr = _pair(text, option)
        if pr is None:
            return None
        for d in pr:
            if d < lo_d or d > gear.tip_diameter:
                raise InputError(
                    option,
                    f"diameter {d:g} must lie between {lo_d:g} (start of the involute) and the "
                    f"tip {gear.tip_diameter:g}",
                )
        return tuple(roll_length_at_diameter(gear, d) for d in pr)

    helix = _pair(args.helix_range, "--helix-range")
    if helix is not None and (helix[0] < 0 or helix[1] > gear.face_width):
        raise InputError("--helix-range", f"must lie within the face width [0, {gear.face_width}]")
    l_h = None
    if args.helix_diameter is not None:
        d = _positive(args.helix_diameter, "--helix-diameter")
        if d < lo_d or d > gear.tip_diameter:
            raise InputError(
                "--helix-diameter", f"must lie between {lo_d:g} and {gear.tip_diameter:g}"
            )
        l_h = roll_length_at_diameter(gear, d)
    share = args.max_outlier_share
    if not (math.isfinite(share) and 0 <= share <= 1):
        raise InputError("--max-outlier-share", f"must lie in [0, 1], got {share!r}")
    return EvaluationOptions(
        active_range=diameters(args.active_range, "--active-range"),
        profile_range=diameters(args.profile_range, "--profile-range"),
        helix_range=helix,
        helix_roll_length=l_h,
        pitch_diameter=_positive(args.pitch_diameter, "--pitch-diameter"),
        profile_filter=_positive(args.profile_filter, "--profile-filter"),
        helix_filter=_positive(args.helix_filter, "--helix-filter"),
        outlier_distance=_positive(args.outlier_distance, "--outlier-distance", False),
        max_outlier_share=share,
        section_tolerance=_positive(args.section_tolerance, "--section-tolerance", False),
        tolerance_basis=args.tolerance_basis,
        edition=args.edition,
    )


def cmd_evaluate(args: argparse.Namespace) -> int:
    """Run ``gearsight evaluate``."""
    from gearsight.io.files import load_gear
    from gearsight.io.output import atomic_write, to_json
    from gearsight.jobs.measurement import evaluate_measurement

    if args.qif is not None and not args.qif.lower().endswith(".qif"):
        from gearsight.errors import InputError

        raise InputError("--qif", f"give a .qif file name, not {args.qif!r}")
    options = options_from_args(args, load_gear(args.gear).gear)
    ev, doc = evaluate_measurement(args.gear, args.measured, options)
    text = to_json(doc)
    html = None
    if args.report:
        from gearsight.outputs.plots.evaluation import report_html

        html = report_html(ev, doc)
    if args.output is None:
        sys.stdout.write(text)
    else:
        atomic_write(args.output, text)
    if html is not None:
        atomic_write(args.report, html)
    if args.qif is not None:
        from gearsight.outputs.qif import qif_results

        atomic_write(args.qif, qif_results(ev, doc))
    if args.output is not None:
        from gearsight.outputs.summary import print_evaluation_summary

        print_evaluation_summary(ev, sys.stdout)
    return 0
