"""The ``gearsight`` command line: a thin layer over the library.

Every user mistake ends in one line ``gearsight: error: FIELD: REASON`` on
stderr and exit code 2, with no traceback and no partial output file.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from gearsight import __version__
from gearsight.cli.signals import Interrupted, catch_signals, exit_code, restore
from gearsight.errors import InputError


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2
        self.exit(2, f"gearsight: error: {message}\n")


def _add_index_args(p: argparse.ArgumentParser, head_default: str | None = "ph10") -> None:
    p.add_argument("--probe", default="typical-plt", help="probe TOML file or preset name")
    p.add_argument("--head", default=head_default, help="head TOML file or preset name")
    p.add_argument(
        "--index",
        action="append",
        metavar="AX,AY,AZ,OX,OY,OZ",
        help="an explicit (a, o) index position instead of a head (repeatable)",
    )


def _parse_index(values: list[str]):
    from gearsight.sight.head import explicit_positions

    a, o = [], []
    for v in values:
        try:
            nums = [float(x) for x in v.replace(";", ",").split(",")]
        except ValueError:
            raise InputError("--index", f"{v!r} is not six comma-separated numbers") from None
        if len(nums) != 6:
            raise InputError("--index", f"{v!r} must have six numbers: a then o")
        a.append(nums[:3])
        o.append(nums[3:])
    return explicit_positions(a, o, "--index")


def _add_point_args(p: argparse.ArgumentParser) -> None:
    """Options that override the gear file's ``[points]`` selection."""
    g = p.add_argument_group("inspection points (override the gear file's [points])")
    g.add_argument("--teeth", help="'all' or comma-separated tooth numbers")
    g.add_argument("--flanks", help="right, left or right,left")
    g.add_argument("--sections", type=int, help="number of axial sections")
    g.add_argument("--points-per-profile", type=int, help="roll angles per profile")
    g.add_argument("--start-diameter", type=float, help="profile range start (mm)")
    g.add_argument("--end-diameter", type=float, help="profile range end (mm)")


def _point_overrides(spec, args):
    """Apply the command-line point options to a PointSpec."""
    from gearsight.geometry.points import PointSpec

    kw = dict(spec.__dict__)
    t = getattr(args, "teeth", None)
    if t:
        if t == "all":
            kw["teeth"] = "all"
        else:
            try:
                kw["teeth"] = tuple(int(x) for x in t.split(","))
            except ValueError:
                raise InputError(
                    "--teeth", f"{t!r} must be 'all' or comma-separated numbers"
                ) from None
    if getattr(args, "flanks", None):
        kw["flanks"] = tuple(x.strip() for x in args.flanks.split(","))
    for name in ("sections", "points_per_profile"):
        v = getattr(args, name, None)
        if v is not None:
            kw[name] = v
    for end in ("start", "end"):
        v = getattr(args, f"{end}_diameter", None)
        if v is not None:
            kw[f"{end}_diameter"] = v
            kw[f"{end}_roll"] = None
    return PointSpec(**kw)


def _setup(args):
    from gearsight.geometry.points import inspection_points
    from gearsight.io.files import load_gear, load_head, load_probe

    gf = load_gear(args.gear)
    spec = _point_overrides(gf.points, args)
    pts = inspection_points(gf.gear, spec)
    probe = index = head_name = None
    if hasattr(args, "probe"):
        probe = load_probe(args.probe)
        if args.index:
            index, head_name = _parse_index(args.index), "explicit (--index)"
        else:
            hf = load_head(args.head)
            index, head_name = hf.positions, hf.name or args.head
    return gf, pts, probe, index, head_name


def cmd_points(args) -> int:
    """Write the inspection points."""
    from gearsight.io.output import points_csv, points_records, write_output

    gf, pts, *_ = _setup(args)
    obj = {"points": points_records(pts)}
    write_output(args.output, obj, lambda: points_csv(pts), sys.stdout)
    return 0


def cmd_windows(args) -> int:
    """Write the windows of every point from every index position."""
    from gearsight.io.output import write_output
    from gearsight.io.plan_out import visibility_record
    from gearsight.io.windows_out import check_window_pairs, windows_csv_chunks, windows_json_chunks
    from gearsight.jobs.plan import job_windows

    gf, pts, probe, index, head_name = _setup(args)
    check_window_pairs(len(pts), len(index))  # before the work, not after
    w, exact = job_windows(
        gf.gear, pts, index, probe, args.visibility, args.scene, args.body_clearance
    )
    record = visibility_record(exact) if exact is not None else {"mode": "planes"}
    write_output(
        args.output,
        lambda: windows_json_chunks(gf, pts, probe, index, head_name, w, visibility=record),
        lambda: windows_csv_chunks(pts, index, w),
        sys.stdout,
    )
    return 0


def cmd_plot(args) -> int:
    """Draw one figure."""
    from gearsight.outputs import plots

    if args.output is None:
        raise InputError("-o", "plot needs an output file (.png or .svg)")
    kind = args.kind
    if kind == "region":
        from gearsight.io.files import load_probe

        ax = plots.plot_allowable_region(load_probe(args.probe))
        plots.save(ax, args.output)
        return 0
    if args.gear is None:
        raise InputError("GEAR", f"plot {kind} needs a gear file")
    gf, pts, probe, index, head_name = _setup(args)
    if kind in ("geometry", "front"):
        ax = plots.plot_gear_geometry(gf.gear, pts, view="top" if kind == "geometry" else "front")
    else:
        from gearsight.cli.commands.figures import windows_label
        from gearsight.jobs.plan import job_windows

        i = args.index_number
        if not 0 <= i < len(index):
            raise InputError("--index-number", f"must lie in 0..{len(index) - 1}")
        one = index.subset([i])  # the exact windows of the one position drawn
        w, exact = job_windows(
            gf.gear, pts, one, probe, args.visibility, args.scene, args.body_clearance
        )
        a, o = index.a[i], index.o[i]
        ax = plots.plot_windows_vs_roll(
            pts,
            w.for_index(0),
            title=f"{gf.gear.name}: a = {np.round(a, 3).tolist()}, o = {np.round(o, 3).tolist()}"
            f"\n{windows_label(exact)}",
        )
    plots.save(ax, args.output)
    return 0


EXIT_INCOMPLETE = 3


def _progress_factory(enabled: bool):
    """A rich progress bar on stderr for long runs, or a no-op."""
    from contextlib import nullcontext

    if not enabled:
        return nullcontext(None)
    from rich.progress import Progress

    return Progress(transient=True, console=_stderr_console())


def _stderr_console():
    from rich.console import Console

    return Console(stderr=True)


def run_plan(args):
    """Load the job's files and run :func:`gearsight.jobs.plan.plan_job` with a progress bar."""
    from gearsight.io.files import load_head, load_machine
    from gearsight.jobs.plan import plan_job
    from gearsight.planning.margins import margins_from_degrees
    from gearsight.sight.thick_sight import thick_from_options

    gf, pts, probe, index, head_name = _setup(args)
    times, machine_name = load_machine(args.machine)
    mounts = None
    if not args.index:  # a head file: plan on each of its mount rolls, or the one given
        head = load_head(args.head).head
        roll = getattr(args, "probe_roll", None)
        if head is not None:
            mounts = head.mounts(None if roll is None else math.radians(roll))
    with _progress_factory(sys.stderr.isatty()) as prog:
        task = prog.add_task("windows", total=None) if prog else None

        def progress(stage, done, total):
            if prog:
                prog.update(task, description=stage, completed=done or 0, total=total)

        return plan_job(
            gf,
            pts,
            probe,
            index,
            head_name,
            times,
            machine_name,
            method=args.method,
            clearance_mm=args.clearance,
            visibility=args.visibility,
            scene=args.scene,
            body_clearance_mm=args.body_clearance,
            mounts=mounts,
            work_limit=getattr(args, "work_limit", None),
            margins=margins_from_degrees(
                getattr(args, "table_margin", None), getattr(args, "angle_margin", None)
            ),
            thick=thick_from_options(
                getattr(args, "beam_radius", None), getattr(args, "aperture_radius", None)
            ),
            progress=progress,
        )


def cmd_plan_line(args, sensor) -> int:
    """Plan helix sweeps for a line scanner (``docs/line-scanner.md``) and write the plan."""
    from gearsight.io.files import load_gear, load_head, load_machine
    from gearsight.io.output import atomic_write, to_json
    from gearsight.jobs.sweep_plan import mounts_of, sweep_plan_job

    gf = load_gear(args.gear)
    gf = replace(gf, points=_point_overrides(gf.points, args))  # --teeth, --flanks, ...
    times, _ = load_machine(args.machine)
    if args.index:
        mounts, head_arg = {0.0: _parse_index(args.index)}, "explicit (--index)"
    else:
        hf = load_head(args.head)
        roll = getattr(args, "probe_roll", None)
        head_arg = args.head
        mounts = (
            hf.head.mounts(None if roll is None else math.radians(roll))
            if hf.head is not None
            else mounts_of(None, hf.positions)
        )
    doc, plan, seconds = sweep_plan_job(
        gf, sensor, args.probe, mounts, head_arg, times, args.scene, plan_path=args.output
    )
    text = to_json(doc)
    if args.output:
        atomic_write(args.output, text)
    else:
        sys.stdout.write(text)
    t = doc["totals"]
    print(
        f"gearsight: line-scan plan: {len(doc['sweeps'])} sweep(s), {t['time_s']:.2f} s "
        f"(lower bound {t['lower_bound_s']:.2f} s, ratio {t['bound_ratio']:.3f}; baseline "
        f"order {t['baseline_time_s']:.2f} s), {len(doc['unreachable'])} flank(s) unreachable; "
        f"planned in {seconds:.2f} s",
        file=sys.stderr,
    )
    if doc["unreachable"] and not getattr(args, "allow_partial", False):
        names = ", ".join(f"tooth {u['tooth']} {u['flank']}" for u in doc["unreachable"])
        print(f"gearsight: unreachable flanks: {names}", file=sys.stderr)
        return EXIT_INCOMPLETE
    return 0


def cmd_plan(args) -> int:
    """Plan the inspection and write the plan file."""
    from gearsight.io.files import load_sensor
    from gearsight.io.output import to_json
    from gearsight.io.plan_out import write_plan
    from gearsight.outputs.summary import print_summary
    from gearsight.sight.line_sensor import LineSensor

    sensor = load_sensor(args.probe)
    if isinstance(sensor, LineSensor):
        return cmd_plan_line(args, sensor)
    job = run_plan(args)
    doc, plans = job.document, job.plans
    layout = getattr(args, "plan_layout", "rows")
    if args.output:
        write_plan(doc, args.output, args.csv, layout)
    elif layout == "columns":
        from gearsight.io.plan_columns import compact, compact_json

        sys.stdout.write(compact_json(compact(doc)))
    else:
        sys.stdout.write(to_json(doc))
    print_summary(plans, sys.stderr if not args.output else sys.stdout)
    rec = doc.get("verification")
    if rec is not None:
        kinds = ", ".join(f"{n} {k}" for k, n in rec["kinds"].items())
        print(
            f"gearsight: planes plan verified in the scene '{rec['scene']}' "
            f"(clearance {rec['clearance_mm']:g} mm, retract {rec['retract_mm']:g} mm): "
            f"{rec['violations']} violation(s)" + (f" ({kinds})" if kinds else ""),
            file=sys.stderr,
        )
        if rec["violations"]:
            print(
                "gearsight: the plan is recorded as failing verify; gearsight export refuses "
                "it: re-plan with --visibility exact (the default)",
                file=sys.stderr,
            )
    chosen = plans[args.method]
    if not chosen.complete:
        print(
            f"gearsight: plan incomplete: {len(chosen.unreachable)} point(s) unreachable "
            "(listed under 'unreachable' with their reasons)",
            file=sys.stderr,
        )
        if not args.allow_partial:
            return EXIT_INCOMPLETE
    return 0


def cmd_main(args) -> int:
    """Run the main job."""
    from gearsight.io.output import folder_lock
    from gearsight.jobs.main import run_main_job

    out = Path(args.output)
    if out.exists() and not out.is_dir():
        raise InputError("-o", f"{out} exists and is not a folder")
    with folder_lock(out, "main"):  # a second run into the folder is refused
        run_main_job(args.gear, out, sys.stdout)
    return 0


def _add_visibility_args(s) -> None:
    """``--visibility`` (exact by default), ``--scene`` and ``--body-clearance``."""
    s.add_argument(
        "--visibility",
        choices=("exact", "planes"),
        default="exact",
        help="windows from exact 3D visibility and clearance in the scene (default; "
        "docs/exact-3d.md) or the paper's collision planes (a planes plan is verified "
        "in the scene and the result recorded)",
    )
    s.add_argument(
        "--scene",
        default="default",
        help="scene TOML file or preset (of the exact windows, or to verify a planes plan in)",
    )
    s.add_argument(
        "--body-clearance",
        type=float,
        metavar="MM",
        help="least distance of probe body and head to gear, fixture and table "
        "(mm; default: the scene file's)",
    )


def _register_command_modules(sub) -> None:
    """Add the subcommands defined in ``gearsight.cli.commands.*``."""
    import importlib
    import pkgutil

    from gearsight.cli import commands

    for mod in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        importlib.import_module(f"{commands.__name__}.{mod.name}").register(sub)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``gearsight`` command."""
    p = _Parser(prog="gearsight", description=__doc__.splitlines()[0])
    p.add_argument("--version", action="version", version=f"gearsight {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    s = sub.add_parser("points", help="inspection points of a gear (JSON or CSV)")
    s.add_argument("gear", help="gear TOML file")
    _add_point_args(s)
    s.add_argument("-o", "--output", help="output file (.json or .csv); stdout JSON if omitted")
    s.set_defaults(func=cmd_points)

    s = sub.add_parser("windows", help="table-angle windows per point and index position")
    s.add_argument("gear")
    _add_point_args(s)
    _add_index_args(s)
    _add_visibility_args(s)
    s.add_argument("-o", "--output")
    s.set_defaults(func=cmd_windows)

    s = sub.add_parser("plot", help="figures: geometry, front, region, windows")
    s.add_argument("kind", choices=("geometry", "front", "region", "windows"))
    s.add_argument("gear", nargs="?")
    _add_point_args(s)
    _add_index_args(s, head_default="smith-zheng-fig14-15")
    s.add_argument("--index-number", type=int, default=0, help="which index position (windows)")
    _add_visibility_args(s)
    s.add_argument("-o", "--output")
    s.set_defaults(func=cmd_plot)

    s = sub.add_parser("plan", help="plan the inspection: setups, table angles, times")
    s.add_argument("gear")
    _add_point_args(s)
    _add_index_args(s)
    s.add_argument("--machine", default="default", help="machine TOML file or preset name")
    s.add_argument("--method", choices=("optimal", "paper"), default="optimal")
    s.add_argument(
        "--clearance",
        type=float,
        default=10.0,
        help="retract/approach distance around table and head moves (mm)",
    )
    s.add_argument(
        "--allow-partial", action="store_true", help="exit 0 even when some points are unreachable"
    )
    _add_visibility_args(s)
    s.add_argument(
        "--table-margin",
        type=float,
        metavar="DEG",
        help="least distance of every table angle from its windows' edges (deg; default 0.1)",
    )
    s.add_argument(
        "--angle-margin",
        type=float,
        metavar="DEG",
        help="least distance of (alpha, phi) from the allowable region's edges (deg; default 1)",
    )
    s.add_argument(
        "--beam-radius",
        type=float,
        metavar="MM",
        help="exact windows keep the laser beam clear as a cylinder of this radius "
        "(mm; default 0.2; 0: a line)",
    )
    s.add_argument(
        "--aperture-radius",
        type=float,
        metavar="MM",
        help="exact windows keep the cone from the spot to a receiver lens of this radius "
        "clear (mm; default 2; 0: a line)",
    )
    s.add_argument(
        "--probe-roll",
        type=float,
        metavar="DEG",
        help="mount the probe at this roll about its beam (deg; default: the planner "
        "chooses among the head file's probe_rolls_deg)",
    )
    s.add_argument(
        "--work-limit",
        type=float,
        metavar="UNITS",
        help="solve the cover with CP-SAT within this deterministic work budget: the same "
        "plan whether or not it is hit (needs the ortools extra)",
    )
    s.add_argument("--csv", help="measurement CSV (default: next to -o with .csv)")
    s.add_argument(
        "--plan-layout",
        choices=("rows", "columns"),
        default="rows",
        help="measurements in plan.json as one object each (default) or as columns, "
        "smaller and faster to write; every command reads both (docs/formats.md)",
    )
    s.add_argument("-o", "--output", help="plan JSON file; stdout if omitted")
    s.set_defaults(func=cmd_plan)

    _register_command_modules(sub)

    s = sub.add_parser("main", help="the main job: everything for one gear into a folder")
    s.add_argument("gear")
    s.add_argument("-o", "--output", default="out")
    s.set_defaults(func=cmd_main)
    return p


def _glue_index(argv: list[str]) -> list[str]:
    """Turn ``--index -1,0,...`` into ``--index=-1,0,...``.

    argparse takes a value starting with '-' for an option, so an approach
    vector with a negative first component would otherwise be rejected.
    """
    out: list[str] = []
    it = iter(argv)
    for a in it:
        if a == "--":
            out.append(a)
            out.extend(it)
            break
        v = next(it, None) if a == "--index" else None
        out.append(a if v is None else f"--index={v}")
    return out


def one_line(text: str) -> str:
    """``text`` with control characters, line breaks and undecodable bytes escaped.

    An error message echoes names from the user's files and arguments; a key
    holding a newline must not break the message into two lines.
    """
    out = []
    for ch in text:
        o = ord(ch)
        if 0xDC80 <= o <= 0xDCFF:  # an undecodable byte (surrogateescape)
            out.append(f"\\x{o - 0xDC00:02x}")
        elif o < 0x20 or 0x7F <= o < 0xA0 or o in (0x2028, 0x2029) or 0xD800 <= o < 0xE000:
            out.append(repr(ch)[1:-1] if o < 0x100 else f"\\u{o:04x}")
        else:
            out.append(ch)
    return "".join(out)


def _io_paths(args) -> None:
    """Refuse outputs that resolve to an input of the same run, or to each other."""
    import os

    from gearsight.io.output import OUTPUT_OPTIONS, check_outputs

    fields = {"output": "-o", "csv": "--csv", "report": "--report", "dmis": "--dmis"}
    outputs = [(fields[d], str(getattr(args, d))) for d in OUTPUT_OPTIONS if getattr(args, d, None)]
    if args.command == "plan" and getattr(args, "output", None) and not getattr(args, "csv", None):
        outputs.append(("--csv", str(Path(args.output).with_suffix(".csv"))))  # the default CSV
    inputs = [
        (d.upper() if d in ("gear", "plan", "measured", "catalogue") else f"--{d}", v)
        for d, v in vars(args).items()
        if d not in OUTPUT_OPTIONS and isinstance(v, str) and os.path.isfile(v)
    ]
    check_outputs(inputs, outputs)


def _check_argv(argv: list[str]) -> None:
    """Refuse arguments that are not valid text (undecodable bytes in a path)."""
    for a in argv:
        if "\x00" in a:
            raise InputError("argument", f"{one_line(a)} holds a NUL character")
        try:
            a.encode("utf-8")
        except UnicodeEncodeError:
            raise InputError(
                "argument", f"{one_line(a)} holds bytes that are not UTF-8 (rename the file)"
            ) from None


def _silence_stdout() -> None:
    """Point stdout at /dev/null, so that Python's final flush cannot fail again."""
    import os

    try:
        fd = os.open(os.devnull, os.O_WRONLY)
        os.dup2(fd, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):
        pass


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script.

    Returns the exit code: 0, 2 for bad input (one line
    ``gearsight: error: FIELD: REASON`` on stderr), 3 for an incomplete plan,
    130 and 143 after SIGINT and SIGTERM (one line ``gearsight: interrupted``;
    temporary files are removed and earlier outputs are kept).
    """
    import errno
    import warnings

    from gearsight.io.output import remove_temporaries

    if sys.stdout is None:  # started with stdout closed
        sys.stdout = _ClosedStream()
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    old = catch_signals()
    try:
        try:
            _check_argv(argv)
            args = parser.parse_args(_glue_index(argv))
            _io_paths(args)
            with warnings.catch_warnings():
                # numpy's floating-point warnings are expected where a file's
                # extreme values are refused by a check after the arithmetic;
                # on the normal path stderr carries only gearsight's own lines.
                warnings.simplefilter("ignore", RuntimeWarning)
                rc = int(args.func(args) or 0)
            sys.stdout.flush()
            return rc
        except InputError as e:
            print(f"gearsight: error: {one_line(str(e))}", file=sys.stderr)
            return 2
        except BrokenPipeError:
            _silence_stdout()
            return 0
        except OSError as e:
            if e.filename is None and e.errno in (errno.ENOSPC, errno.EBADF, errno.EIO):
                # writing stdout failed (a full device, a closed descriptor)
                print(f"gearsight: error: stdout: cannot write: {e.strerror or e}", file=sys.stderr)
                _silence_stdout()
                return 2
            raise
    except (KeyboardInterrupt, Interrupted) as e:
        remove_temporaries()
        print("gearsight: interrupted", file=sys.stderr)
        return exit_code(e)
    finally:
        restore(old)


class _ClosedStream:
    """Stands in for a closed stdout: every write fails as writing fd 1 would."""

    def write(self, s: str) -> int:
        import errno
        import os

        raise OSError(errno.EBADF, os.strerror(errno.EBADF))

    def flush(self) -> None:
        """Nothing is buffered."""

    def isatty(self) -> bool:
        """Never a terminal."""
        return False

    def fileno(self) -> int:
        """No file descriptor."""
        raise ValueError("stdout is closed")
