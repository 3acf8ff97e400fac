"""Readers for the gear, probe and head TOML files (formats: ``docs/formats.md``).

Degrees appear only here, at the edge: every ``*_deg`` key is converted to rad.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from gearsight.errors import InputError
from gearsight.geometry.gear import Gear, gear_from_iso21771
from gearsight.geometry.points import PointSpec
from gearsight.io.schema import Table, only_tables, read_toml
from gearsight.metrology.modifications import DesignModifications
from gearsight.sight.head import Head, IndexPositions, explicit_positions
from gearsight.sight.line_sensor import MAX_POINTS_PER_LINE, Housing, LineSensor
from gearsight.sight.probe import AllowableRegion, CollisionConstants, PolygonRegion, Probe

PRESET_DIR = "data"

#: Field names of the paper set and the ISO 21771 keys that determine them.
_ISO_FIELD = {
    "gear.outside_diameter": "gear.tip_diameter",
    "gear.root_diameter": "gear.root_diameter",
    "gear.reference_diameter": "gear.normal_module",
    "gear.base_diameter": "gear.normal_pressure_angle_deg",
    "gear.tooth_thickness": "gear.profile_shift",
}
#: Upper limit on the index positions of a head file (a PH10-type head has 720).
MAX_INDEX_POSITIONS = 1_000_000


@dataclass(frozen=True)
class GearFile:
    """A parsed gear file: the gear and what to inspect on it."""

    gear: Gear
    points: PointSpec
    path: str
    #: The design flank modifications of the ``[modifications]`` table; None without one.
    modifications: DesignModifications | None = None


def _points_spec(t: Table | None) -> PointSpec:
    if t is None:
        return PointSpec()
    kw = {}
    if t.has("teeth"):
        v = t.raw("teeth")
        if v != "all" and not (
            isinstance(v, list)
            and v
            and all(isinstance(x, int) and not isinstance(x, bool) for x in v)
        ):
            raise InputError(t.name("teeth"), "must be 'all' or a non-empty list of tooth numbers")
        kw["teeth"] = v if v == "all" else tuple(v)
    if t.has("flanks"):
        v = t.raw("flanks")
        if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
            raise InputError(t.name("flanks"), "must be a list of 'right' and/or 'left'")
        kw["flanks"] = tuple(v)
    if t.has("sections"):
        v = t.raw("sections")
        if isinstance(v, bool) or not isinstance(v, (int, list)):
            raise InputError(t.name("sections"), "must be a count or a list of z positions (mm)")
        if isinstance(v, list):
            for x in v:
                if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
                    raise InputError(
                        t.name("sections"), f"z positions must be finite numbers, got {x!r}"
                    )
            v = tuple(float(x) for x in v)
        kw["sections"] = v
    for key in ("start_diameter", "end_diameter"):
        if t.has(key):
            kw[key] = t.number(key, positive=True)
    for key in ("start_roll_deg", "end_roll_deg"):
        if t.has(key):
            kw[key.replace("_deg", "")] = math.radians(t.number(key, nonnegative=True))
    if t.has("points_per_profile"):
        kw["points_per_profile"] = t.integer("points_per_profile", lo=1)
    t.finish()
    return PointSpec(**kw)


def parse_gear(doc: dict, path: str = "<gear>") -> GearFile:
    """Build a gear from a parsed TOML document (see ``docs/formats.md``)."""
    only_tables(doc, ("gear", "points", "modifications"), "gear")
    t = Table(doc.get("gear"), "gear")
    pset = t.string("parameter_set", "paper", choices=("paper", "iso21771"))
    name = t.string("name", "")
    if pset == "paper":
        kind = t.string("tooth_thickness_type", "chordal", choices=("chordal", "arc"))
        d_c = t.number("reference_diameter", positive=True)
        thick = t.number("tooth_thickness", positive=True)
        if kind == "arc":
            thick = d_c * math.sin(thick / d_c)
        gear = Gear(
            teeth=t.integer("teeth", lo=3),
            tip_diameter=t.number("outside_diameter", positive=True),
            base_diameter=t.number("base_diameter", positive=True),
            root_diameter=t.number("root_diameter", positive=True),
            reference_diameter=d_c,
            tooth_thickness=thick,
            face_width=t.number("face_width", positive=True),
            helix_angle=math.radians(t.number("helix_angle_deg", 0.0, lo=-80, hi=80)),
            name=name,
        )
    else:
        if t.has("tip_diameter") and t.has("addendum_factor"):
            raise InputError("gear.addendum_factor", "give either tip_diameter or addendum_factor")
        if t.has("root_diameter") and t.has("dedendum_factor"):
            raise InputError("gear.dedendum_factor", "give either root_diameter or dedendum_factor")
        helix = t.number("helix_angle_deg", 0.0, nonnegative=True, hi=80)
        iso = dict(
            teeth=t.integer("teeth", lo=3),
            normal_module=t.number("normal_module", positive=True),
            normal_pressure_angle=math.radians(
                t.number("normal_pressure_angle_deg", positive=True, hi=45)
            ),
            helix_angle=math.radians(helix),
            hand=t.string("hand", "spur" if helix == 0 else ..., choices=("right", "left", "spur")),
            profile_shift=t.number("profile_shift", 0.0),
            face_width=t.number("face_width", positive=True),
            tip_diameter=t.number("tip_diameter", None, positive=True),
            root_diameter=t.number("root_diameter", None, positive=True),
            addendum_factor=t.number("addendum_factor", 1.0, nonnegative=True),
            dedendum_factor=t.number("dedendum_factor", 1.25, nonnegative=True),
            thickness_allowance=t.number("thickness_allowance", 0.0, nonnegative=True),
            name=name,
        )
        try:
            gear = gear_from_iso21771(**iso)
        except InputError as e:
            # consistency checks speak the paper set's names; say the ISO key instead
            raise InputError(_ISO_FIELD.get(e.field, e.field), e.reason) from None
    t.finish()
    pts = _points_spec(Table(doc["points"], "points") if "points" in doc else None)
    mods = None
    if "modifications" in doc:  # checked here, so that a bad key fails when the file is read
        from gearsight.geometry.points import roll_range
        from gearsight.io.deviations_file import parse_modifications

        mods = parse_modifications(doc["modifications"], gear, roll_range(gear, pts))
    return GearFile(gear=gear, points=pts, path=path, modifications=mods)


def load_gear(path: str | Path) -> GearFile:
    """Read a gear TOML file."""
    return parse_gear(read_toml(path, "gear"), str(path))


def parse_probe(doc: dict, path: str = "<probe>") -> Probe:
    """Build a probe from a parsed TOML document (see ``docs/formats.md``).

    A ``[sensor]`` table is checked too (:func:`parse_sensor`), so a bad
    line-scanner file fails whatever command reads it; the point-laser
    parameters are returned.
    """
    sensor = parse_sensor(doc, path)
    return sensor.probe if isinstance(sensor, LineSensor) else sensor


def parse_sensor(doc: dict, path: str = "<probe>") -> Probe | LineSensor:
    """The probe file's sensor: a point laser, or a line scanner for ``[sensor] kind = "line"``.

    The ``[sensor]`` table (``docs/line-scanner.md``): ``kind`` is
    ``"point"`` (the default, no other key) or ``"line"`` with
    ``fan_angle_deg`` in (0, 180), ``points_per_line`` >= 2 and
    ``line_rate_hz`` > 0. A line scanner takes its standoff, depth of field
    (``measuring_range_mm``), triangulation angle, allowable region and
    collision constants from the ``[probe]`` table.
    """
    only_tables(doc, ("probe", "sensor"), "probe")
    probe = _parse_point_probe(doc, path)
    if "sensor" not in doc:
        return probe
    t = Table(doc["sensor"], "sensor")
    kind = t.string("kind", "point", choices=("point", "line"))
    if kind == "point":
        t.finish()
        return probe
    fan = t.number("fan_angle_deg", positive=True)
    if fan >= 180.0:
        raise InputError(t.name("fan_angle_deg"), f"must be below 180 degrees, got {fan:g}")
    n = t.integer("points_per_line", lo=2)
    if n > MAX_POINTS_PER_LINE:
        raise InputError(t.name("points_per_line"), f"must be <= {MAX_POINTS_PER_LINE}, got {n}")
    rate = t.number("line_rate_hz", positive=True, hi=1e6)
    housing = _parse_housing(t.table("housing"))
    t.finish()
    if probe.measuring_range >= 2.0 * probe.standoff:
        raise InputError(
            "probe.measuring_range_mm",
            f"the depth of field {probe.measuring_range:g} mm must be less than twice the "
            f"standoff {probe.standoff:g} mm (its near end would lie behind the emitter)",
        )
    return LineSensor(
        probe=probe,
        fan_angle=math.radians(fan),
        points_per_line=n,
        line_rate=rate,
        name=probe.name,
        source=probe.source,
        housing=housing,
    )


def _parse_housing(h: Table | None) -> Housing | None:
    """The ``[sensor.housing]`` table: the scanner's body box (mm), or None when absent or off.

    ``enabled = false`` leaves the scene file's probe body in its place.
    """
    if h is None:
        return None
    on = h.raw("enabled", True)
    if not isinstance(on, bool):
        raise InputError(h.name("enabled"), f"must be true or false, got {on!r}")
    out = Housing(
        width=h.number("width_mm", positive=True, hi=1000.0),
        margin=h.number("margin_mm", nonnegative=True, hi=1000.0),
        length=h.number("length_mm", positive=True, hi=1000.0),
    )
    h.finish()
    return out if on else None


def _parse_point_probe(doc: dict, path: str) -> Probe:
    """The ``[probe]`` table: the point laser's parameters."""
    t = Table(doc.get("probe"), "probe")
    theta = math.radians(t.number("triangulation_angle_deg", positive=True, hi=80))
    standoff = t.number("standoff_mm", positive=True)
    mrange = t.number("measuring_range_mm", positive=True)
    name = t.string("name", "")
    source = t.string("source", "")
    r = t.table("region", required=True)
    assert r is not None
    if r.has("polygon_deg"):
        poly = r.raw("polygon_deg")
        if not isinstance(poly, list) or len(poly) < 3:
            raise InputError(r.name("polygon_deg"), "must list at least 3 [alpha, phi] vertices")
        verts = []
        for v in poly:
            if (
                not isinstance(v, list)
                or len(v) != 2
                or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)
                or not all(math.isfinite(x) for x in v)
            ):
                raise InputError(r.name("polygon_deg"), f"vertex {v!r} is not a pair of numbers")
            if not 0 <= v[0] <= 90:
                raise InputError(r.name("polygon_deg"), f"alpha {v[0]} must lie in [0, 90] deg")
            verts.append(v)
        region: AllowableRegion | PolygonRegion = PolygonRegion(np.radians(np.array(verts)))
    else:
        ang = {
            k: math.radians(r.number(f"{k}_deg", lo=0, hi=180))
            for k in (
                "alpha1_max",
                "phi2_max",
                "alpha2_max",
                "phi3_max",
                "alpha3_min",
                "alpha3_max",
            )
        }
        if ang["alpha1_max"] > math.pi / 2:
            raise InputError(r.name("alpha1_max_deg"), "must not exceed 90 degrees")
        if ang["alpha3_min"] > ang["alpha3_max"]:
            raise InputError(r.name("alpha3_min_deg"), "must not exceed alpha3_max_deg")
        region = AllowableRegion(**ang)
    r.finish()
    c = t.table("collision", required=True)
    assert c is not None
    coll = CollisionConstants(
        c_a=(c.number("c_a1", positive=True, hi=1), c.number("c_a2", nonnegative=True, hi=1)),
        c_o_max=(c.number("c_o1_max", positive=True), c.number("c_o2_max", nonnegative=True)),
        c_o=c.number("c_o", math.tan(theta), positive=True),
    )
    c.finish()
    t.finish()
    return Probe(
        name=name,
        standoff=standoff,
        measuring_range=mrange,
        triangulation_angle=theta,
        region=region,
        collision=coll,
        source=source or path,
    )


@dataclass(frozen=True)
class HeadFile:
    """A parsed head file: the head (if kinematic) and its index positions."""

    name: str
    positions: IndexPositions
    head: Head | None


def parse_head(doc: dict, path: str = "<head>") -> HeadFile:
    """Build a head from a parsed TOML document (see ``docs/formats.md``)."""
    only_tables(doc, ("head", "index"), "head")
    if "index" in doc:
        entries = doc["index"]
        if not isinstance(entries, list) or not entries:
            raise InputError("index", "must be an array of tables [[index]] with a and o")
        a, o = [], []
        for i, e in enumerate(entries):
            t = Table(e, f"index[{i}]")
            a.append(t.vector("a"))
            o.append(t.vector("o"))
            t.finish()
        name = ""
        if "head" in doc:
            h = Table(doc["head"], "head")
            name = h.string("name", "")
            h.finish()
        return HeadFile(name=name, positions=explicit_positions(a, o, "index"), head=None)
    t = Table(doc.get("head"), "head")
    vals = {}
    counts: dict[str, float] = {}
    for axis, lo_lim, hi_lim in (("a", 0.0, 180.0), ("b", -360.0, 360.0)):
        step = t.number(f"{axis}_step_deg", positive=True, hi=180)
        lo = t.number(f"{axis}_min_deg", lo=lo_lim, hi=hi_lim)
        hi = t.number(f"{axis}_max_deg", lo=lo_lim, hi=hi_lim)
        if hi < lo:
            raise InputError(t.name(f"{axis}_max_deg"), f"must not be below {axis}_min_deg")
        if axis == "b" and hi - lo > 360:
            raise InputError(t.name("b_max_deg"), "the B range must not exceed one turn")
        vals[axis] = (math.radians(step), math.radians(lo), math.radians(hi))
        n_steps = (hi - lo) / step  # may be inf for a denormal step
        counts[axis] = math.floor(n_steps + 1e-9) + 1 if n_steps < MAX_INDEX_POSITIONS else math.inf
    if counts["a"] * counts["b"] > MAX_INDEX_POSITIONS:
        raise InputError(
            t.name("a_step_deg" if counts["a"] > counts["b"] else "b_step_deg"),
            f"the steps give more than {MAX_INDEX_POSITIONS} index positions",
        )
    head = Head(
        name=t.string("name", ""),
        a_step=vals["a"][0],
        a_min=vals["a"][1],
        a_max=vals["a"][2],
        b_step=vals["b"][0],
        b_min=vals["b"][1],
        b_max=vals["b"][2],
        probe_roll=math.radians(t.number("probe_roll_deg", 0.0, lo=-360, hi=360)),
        probe_rolls=_rolls(t),
    )
    t.finish()
    return HeadFile(name=head.name, positions=head.positions(), head=head)


def _rolls(t: Table) -> tuple[float, ...]:
    """The head's possible mount rolls, ``probe_rolls_deg`` (rad; empty when absent)."""
    raw = t.raw("probe_rolls_deg", None)
    if raw is None:
        return ()
    if not isinstance(raw, list) or not raw:
        raise InputError(t.name("probe_rolls_deg"), "must be a non-empty list of angles in deg")
    out = []
    for v in raw:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not -360 <= v <= 360:
            raise InputError(t.name("probe_rolls_deg"), f"{v!r} is not an angle in [-360, 360] deg")
        out.append(math.radians(v))
    if len(set(out)) != len(out):
        raise InputError(t.name("probe_rolls_deg"), "lists a roll twice")
    return tuple(out)


def _preset_or_path(arg: str, kind: str) -> tuple[dict, str]:
    p = Path(arg)
    if p.suffix == ".toml" or p.exists():
        return read_toml(p, kind), str(p)
    res = resources.files("gearsight").joinpath(PRESET_DIR, f"{kind}s", f"{arg}.toml")
    if not res.is_file():
        raise InputError(
            kind, f"{arg!r} is neither a file nor a {kind} preset ({', '.join(presets(kind))})"
        )
    import tomllib

    return tomllib.loads(res.read_text(encoding="utf-8")), f"preset:{arg}"


def presets(kind: str) -> list[str]:
    """Names of the shipped presets of a kind ('probe', 'head' or 'machine')."""
    d = resources.files("gearsight").joinpath(PRESET_DIR, f"{kind}s")
    return sorted(p.name[:-5] for p in d.iterdir() if p.name.endswith(".toml"))


def load_probe(arg: str | Path = "typical-plt") -> Probe:
    """Read a probe file, or a preset by name."""
    doc, src = _preset_or_path(str(arg), "probe")
    return parse_probe(doc, src)


def load_machine(arg: str | Path = "default"):
    """Read a machine (timing) file, or a preset by name; returns (MachineTimes, name)."""
    from gearsight.planning.timing import MachineTimes

    doc, src = _preset_or_path(str(arg), "machine")
    only_tables(doc, ("machine",), "machine")
    t = Table(doc.get("machine", {}), "machine")
    name = t.string("name", Path(str(arg)).stem)
    values = {k: v for k, v in t.data.items() if k != "name"}
    return MachineTimes.from_mapping(values, section="machine"), name


def load_sensor(arg: str | Path = "typical-plt") -> Probe | LineSensor:
    """Read a probe file or preset: a :class:`Probe`, or a :class:`LineSensor` (line scanner)."""
    doc, src = _preset_or_path(str(arg), "probe")
    return parse_sensor(doc, src)


def load_head(arg: str | Path = "ph10") -> HeadFile:
    """Read a head file, or a preset by name."""
    doc, src = _preset_or_path(str(arg), "head")
    return parse_head(doc, src)
