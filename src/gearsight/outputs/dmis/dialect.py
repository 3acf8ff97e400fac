"""The DMIS statement table and the dialects built from it (``docs/dmis.md``).

:data:`STATEMENTS` holds every form the writer emits, each marked public or
assumed. A :class:`Dialect` is a full set of forms plus the conventions of a
controller family (sign and range of the table angle, head B offset,
coordinates turning with the table or not); it renders statements and
matches them back. :data:`DIALECTS` lists the dialects offered on the
command line.
"""

from __future__ import annotations

import dataclasses
import math
import re
import string
import types
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from gearsight.errors import InputError
from gearsight.outputs.dmis.text import ANGLE_DECIMALS, TWO_PI, fmt


@dataclass(frozen=True)
class Form:
    """One statement form of the writer.

    Attributes
    ----------
    template : str
        The statement with ``{field}`` placeholders (:data:`KIND_FIELDS` lists
        the fields the writer supplies for each kind). Everything else is
        literal text.
    source : {"public", "assumed"}
        ``"public"`` when the form was seen in public DMIS material
        (``docs/dmis.md`` lists it), ``"assumed"`` when it is written from the
        best available description and must be checked against the controller.
    note : str
        What the statement does and what its fields mean.
    """

    template: str
    source: str
    note: str = ""


#: Fields the writer supplies for each statement kind; a template may use any subset
#: (the parser needs the ones in :data:`_REQUIRED_FIELDS`). Every field is a number
#: except ``label`` (a DMIS label), ``title`` (quoted text) and ``version``.
KIND_FIELDS: dict[str, tuple[str, ...]] = {
    "header": ("title", "version"),
    "units": (),
    "mode": (),
    "approach": ("dist",),
    "retract": ("dist",),
    "clearance": ("dist",),
    "table_def": ("label", "x", "y", "z", "i", "j", "k"),
    "sensor_ab": (
        "label", "A", "B", "ai", "aj", "ak", "ni", "nj", "nk", "oi", "oj", "ok",
        "standoff", "range",
    ),
    "sensor_vec": (
        "label", "ai", "aj", "ak", "ni", "nj", "nk", "oi", "oj", "ok", "standoff", "range",
    ),
    "recall_sensor": ("label",),
    "select": ("label",),
    "table_move": ("label", "angle"),
    "face_def": ("label", "x", "y", "z", "i", "j", "k"),
    "axis_def": ("label", "x", "y", "z", "i", "j", "k"),
    "datum_nominal": ("label", "datum"),
    "const_mid": ("label", "first", "second"),
    "datum_actual": ("label", "datum"),
    "datum_set": ("label", "primary", "secondary", "tertiary"),
    "datum_rotate": ("label", "angle"),
    "feature": ("label", "x", "y", "z", "i", "j", "k"),
    "meas": ("label",),
    "goto": ("x", "y", "z"),
    "ptmeas": ("x", "y", "z", "i", "j", "k"),
    "endmes": (),
    "output": ("label",),
    "end": (),
}  # fmt: skip

#: Fields that hold labels (a DMIS label, or a datum letter), not numbers.
LABEL_FIELDS = ("label", "first", "second", "datum", "primary", "secondary", "tertiary")

#: Fields :func:`parse_program` needs to recover the plan; a tuple of alternatives
#: means that one of the groups must be present.
_REQUIRED_FIELDS: dict[str, tuple[tuple[str, ...], ...]] = {
    "header": (("title",),),
    "approach": (("dist",),),
    "retract": (("dist",),),
    "clearance": (("dist",),),
    "table_def": (("label",),),
    "sensor_ab": (("label", "A", "B"),),
    "sensor_vec": (("label", "ai", "aj", "ak", "oi", "oj", "ok"),
                   ("label", "ni", "nj", "nk", "oi", "oj", "ok")),
    "recall_sensor": (("label",),),
    "select": (("label",),),
    "table_move": (("label", "angle"),),
    "face_def": (("label",),),
    "axis_def": (("label",),),
    "datum_nominal": (("label", "datum"),),
    "const_mid": (("label", "first", "second"),),
    "datum_actual": (("label", "datum"),),
    "datum_set": (("label", "primary", "secondary", "tertiary"),),
    "datum_rotate": (("label", "angle"),),
    "feature": (("label", "x", "y", "z", "i", "j", "k"),),
    "meas": (("label",),),
    "output": (("label",),),
    "goto": (("x", "y", "z"),),
    "ptmeas": (("x", "y", "z", "i", "j", "k"),),
}  # fmt: skip

#: The statement table: every form the writer emits, for the default dialect.
#: ``docs/dmis.md`` reproduces it; a dialect replaces entries of it.
STATEMENTS: dict[str, Form] = {
    "header": Form("DMISMN/'{title}',{version}", "public", "program start: title, DMIS version"),
    "units": Form("UNITS/MM,ANGDEC", "public", "lengths in mm, angles in decimal degrees"),
    "mode": Form("MODE/PROG,MAN", "public", "programmed mode"),
    "approach": Form("SNSET/APPRCH,{dist}", "public", "approach distance (mm)"),
    "retract": Form("SNSET/RETRCT,{dist}", "public", "retract distance (mm)"),
    "clearance": Form("SNSET/CLRSRF,{dist}", "public", "clearance surface distance (mm)"),
    "table_def": Form(
        "RT({label})=ROTDEF/{x},{y},{z},{i},{j},{k}",
        "assumed",
        "rotary table: centre (mm) and axis in the part frame at omega = 0",
    ),
    "sensor_ab": Form(
        "S({label})=SNSDEF/LASER,INDEX,POL,{A},{B},0,0,1,{standoff},{range}",
        "assumed",
        "laser on an indexable head: tilt A and rotation B (deg), the sensor axis "
        "at A = B = 0 (0,0,1: from the spot up to the sensor), standoff and "
        "measuring range (mm); modelled on the public SNSDEF/PROBE,INDEX,POL form",
    ),
    "sensor_vec": Form(
        "S({label})=SNSDEF/LASER,INDEX,VEC,{ni},{nj},{nk},{oi},{oj},{ok},{standoff},{range}",
        "assumed",
        "laser at an explicit (a, o) index position: sensor axis -a (from the spot "
        "to the sensor) and triangulation direction o in the machine frame, "
        "standoff and measuring range (mm)",
    ),
    "recall_sensor": Form(
        "RECALL/SA({label})",
        "assumed",
        "the calibrated sensor SA(label): the result of the sensor's calibration "
        "(CALIB/SENS on the reference sphere, run before the program) recalled by label",
    ),
    "select": Form(
        "SNSLCT/SA({label})",
        "assumed",
        "select the calibrated sensor (head index position); SNSLCT/S(label) is public",
    ),
    "table_move": Form(
        "ROTAB/RT({label}),ABSL,SHORT,{angle}",
        "assumed",
        "turn the table to an absolute angle (deg) the short way",
    ),
    "face_def": Form(
        "F({label})=FEAT/PLANE,CART,{x},{y},{z},{i},{j},{k}",
        "public",
        "the gear's reference face: a point (mm) and the normal, on the table top",
    ),
    "axis_def": Form(
        "F({label})=FEAT/LINE,UNBND,CART,{x},{y},{z},{i},{j},{k}",
        "assumed",
        "the table axis: a point (mm) and the direction, from the calibrated table",
    ),
    "datum_nominal": Form(
        "DATDEF/F({label}),DAT({datum})",
        "assumed",
        "a datum from a nominal feature (the face and axis that the table defines); "
        "DATDEF/FA(label),DAT(x) is public",
    ),
    "const_mid": Form(
        "CONST/POINT,F({label}),MIDPT,FA({first}),FA({second})",
        "assumed",
        "the midpoint of two measured points (CONST/CIRCLE,F(),BF,FA()... is public)",
    ),
    "datum_actual": Form(
        "DATDEF/FA({label}),DAT({datum})", "public", "a datum from an actual feature"
    ),
    "datum_set": Form(
        "D({label})=DATSET/DAT({primary}),ZDIR,ZORIG,DAT({secondary}),XORIG,YORIG,"
        "DAT({tertiary}),XDIR",
        "assumed",
        "the part frame: z along the face normal from the face, x and y origin on the "
        "table axis, x towards the tooth-space midpoint (the DATSET form "
        "DAT(A),ZDIR,ZORIG,DAT(B),YDIR,YORIG,DAT(C),XORIG is public)",
    ),
    "datum_rotate": Form(
        "D({label})=ROTATE/ZAXIS,{angle}",
        "assumed",
        "turn the part frame about its z axis by angle (deg, counter-clockwise)",
    ),
    "feature": Form(
        "F({label})=FEAT/POINT,CART,{x},{y},{z},{i},{j},{k}",
        "public",
        "nominal point (mm) and outward unit normal",
    ),
    "meas": Form("MEAS/POINT,F({label}),1", "public", "measure the point: one sample"),
    "goto": Form("GOTO/{x},{y},{z}", "public", "move the sensor's measuring point (mm)"),
    "ptmeas": Form(
        "PTMEAS/CART,{x},{y},{z},{i},{j},{k}",
        "public",
        "the sample: nominal point (mm) and the vector from the point to the sensor (-a)",
    ),
    "endmes": Form("ENDMES", "public", "end of the measurement block"),
    "output": Form("OUTPUT/FA({label})", "public", "report the actual feature"),
    "end": Form("ENDFIL", "public", "end of the program"),
}

_NUMBER = r"[-+]?(?:\d+(?:\.\d*)?|\.\d+)"
_FIELD_PATTERNS = {
    **{f: r"[A-Za-z0-9_]+" for f in LABEL_FIELDS},
    "title": r"[^'$]*",
    "version": r"\d{2}\.\d{1,2}",
    "table": r"[A-Za-z0-9_]+",  # the table label of the sweep forms (outputs/dmis/sweeps.py)
    "lines": r"\d+",
}
_MAJOR = re.compile(r"^(?:[A-Z]{1,2}\([A-Za-z0-9_]*\)=)?([A-Z]{2,6})(?:/|$)")
_LABELS = re.compile(r"\b[A-Z]{1,2}\(([^)]*)\)")
_QUOTED = re.compile(r"'[^']*'")
_TABLE_RANGES = ("0..360", "-180..180")


def _template_fields(template: str) -> list[str]:
    return [f for _, f, _, _ in string.Formatter().parse(template) if f is not None]


def _template_regex(template: str) -> re.Pattern[str]:
    parts, seen = [], set()
    for literal, name, _, _ in string.Formatter().parse(template):
        parts.append(re.escape(literal))
        if name is None:
            continue
        if name in seen:
            parts.append(f"(?P={name})")
        else:
            seen.add(name)
            parts.append(f"(?P<{name}>{_FIELD_PATTERNS.get(name, _NUMBER)})")
    return re.compile("".join(parts) + r"\Z")


def _major_word(statement: str) -> str | None:
    m = _MAJOR.match(statement)
    return m.group(1) if m else None


@dataclass(frozen=True)
class Dialect:
    """The statement forms and conventions of one DMIS controller family.

    Attributes
    ----------
    name : str
        Short name (``gearsight export --dialect NAME``).
    description : str
        One line, written as a comment into the program.
    forms : mapping of str to Form
        A form for every kind of :data:`KIND_FIELDS` (default :data:`STATEMENTS`).
    version : str
        The DMIS version in ``DMISMN``, e.g. ``"05.3"``.
    table_label : str
        Label of the rotary table, ``RT(label)``.
    table_sign : {1, -1}
        The commanded table angle is ``table_sign * omega`` in degrees, omega
        being gearsight's table angle (counter-clockwise positive seen from +z,
        ``docs/conventions.md``). +1: the controller counts counter-clockwise
        positive (seen from above); -1: clockwise positive.
    table_range : {"0..360", "-180..180"}
        Range of the commanded angle: [0, 360) or [-180, 180) deg.
    head_b_sign : {1, -1}
        ``B_dmis = head_b_sign * B + head_b_offset_deg`` (deg), wrapped into
        [-180, 180) when it leaves [-180, 180]; the tilt A is written as it is.
    head_b_offset_deg : float
        See ``head_b_sign`` (deg); for heads whose B = 0 differs from gearsight's.
    coordinates : {"part", "machine"}
        ``"part"``: points, vectors and moves in the gear frame at omega = 0
        (the controller turns them with the table). ``"machine"``: in the
        machine frame at the commanded table angle, for controllers whose
        coordinate system does not turn with the table.
    """

    name: str
    description: str
    forms: Mapping[str, Form] = field(default_factory=lambda: dict(STATEMENTS))
    version: str = "05.3"
    table_label: str = "RTAB"
    table_sign: int = 1
    table_range: str = "0..360"
    head_b_sign: int = 1
    head_b_offset_deg: float = 0.0
    coordinates: str = "part"
    _regex: Mapping[str, re.Pattern[str]] = field(
        init=False, repr=False, compare=False, default_factory=dict
    )
    _by_major: Mapping[str, tuple[str, ...]] = field(
        init=False, repr=False, compare=False, default_factory=dict
    )

    def __post_init__(self):
        missing = [k for k in KIND_FIELDS if k not in self.forms]
        extra = [k for k in self.forms if k not in KIND_FIELDS]
        if missing or extra:
            raise ValueError(f"dialect {self.name}: missing forms {missing}, unknown {extra}")
        if self.table_sign not in (1, -1) or self.head_b_sign not in (1, -1):
            raise ValueError(f"dialect {self.name}: signs must be +1 or -1")
        if self.table_range not in _TABLE_RANGES:
            raise ValueError(f"dialect {self.name}: table_range must be one of {_TABLE_RANGES}")
        if self.coordinates not in ("part", "machine"):
            raise ValueError(f"dialect {self.name}: coordinates must be 'part' or 'machine'")
        if not math.isfinite(self.head_b_offset_deg):
            raise ValueError(f"dialect {self.name}: head_b_offset_deg must be finite")
        if not re.fullmatch(_FIELD_PATTERNS["version"], self.version):
            raise ValueError(f"dialect {self.name}: version must look like 05.2")
        if not re.fullmatch(r"[A-Z][A-Z0-9_]{0,15}", self.table_label):
            raise ValueError(f"dialect {self.name}: table_label must be a label of <= 16 chars")
        regex, by_major = {}, {}
        for kind, form in self.forms.items():
            fields = _template_fields(form.template)
            bad = [f for f in fields if f not in KIND_FIELDS[kind]]
            if bad:
                raise ValueError(f"dialect {self.name}: {kind} uses unknown fields {bad}")
            need = _REQUIRED_FIELDS.get(kind, ((),))
            if not any(set(group) <= set(fields) for group in need):
                raise ValueError(f"dialect {self.name}: {kind} lacks the fields {need[0]}")
            if form.source not in ("public", "assumed"):
                raise ValueError(f"dialect {self.name}: {kind} source must be public or assumed")
            major = _major_word(form.template.replace("{label}", "L"))
            if major is None:
                raise ValueError(f"dialect {self.name}: {kind} does not start with a major word")
            regex[kind] = _template_regex(form.template)
            by_major.setdefault(major, []).append(kind)
        object.__setattr__(self, "forms", types.MappingProxyType(dict(self.forms)))
        object.__setattr__(self, "_regex", types.MappingProxyType(regex))
        object.__setattr__(
            self, "_by_major", types.MappingProxyType({k: tuple(v) for k, v in by_major.items()})
        )

    def render(self, kind: str, **fields: str) -> str:
        """One statement of ``kind`` with its fields (already formatted text)."""
        return self.forms[kind].template.format(**fields)

    def match(self, statement: str) -> tuple[str, dict[str, str]] | None:
        """The kind and fields of a statement, or None when no form matches."""
        major = _major_word(statement)
        for kind in self._by_major.get(major or "", ()):
            m = self._regex[kind].match(statement)
            if m:
                return kind, m.groupdict()
        return None

    def table_angle_text(self, omega: float) -> str:
        """The commanded table angle (deg, formatted) for gearsight's omega (rad)."""
        deg = self.table_sign * math.degrees(omega)
        if self.table_range == "0..360":
            v = deg % 360.0
            text = fmt(v, ANGLE_DECIMALS)
            return "0.0" if float(text) >= 360.0 else text
        v = (deg + 180.0) % 360.0 - 180.0
        text = fmt(v, ANGLE_DECIMALS)
        return "-180.0" if float(text) >= 180.0 else text

    def omega_from_table(self, angle_deg: float) -> float:
        """The omega of gearsight (rad, in [0, 2 pi)) for a commanded table angle (deg)."""
        return math.radians(self.table_sign * angle_deg) % TWO_PI

    def head_b(self, b_deg: float) -> float:
        """The B written for gearsight's head rotation B (deg)."""
        b = self.head_b_sign * b_deg + self.head_b_offset_deg
        if not -180.0 <= b <= 180.0:
            b = (b + 180.0) % 360.0 - 180.0
        return b

    def head_b_inverse(self, b_dmis: float) -> float:
        """The head rotation B of gearsight (deg, modulo 360) for a written B."""
        return self.head_b_sign * (b_dmis - self.head_b_offset_deg)


#: The default dialect: the public forms plus the assumed DMIS 5 forms of :data:`STATEMENTS`.
DEFAULT_DIALECT = Dialect(
    name="default",
    description="DMIS 05.3; the forms marked assumed in docs/dmis.md are unconfirmed",
)

#: A PC-DMIS-like variant: signed table angles, the laser written as an indexed
#: probe (the public SNSDEF/PROBE form, stylus length = standoff, tip diameter 0).
PCDMIS_DIALECT = dataclasses.replace(
    DEFAULT_DIALECT,
    name="pcdmis",
    description="PC-DMIS-like: signed table angles, laser as SNSDEF/PROBE (assumed)",
    forms={
        **STATEMENTS,
        "sensor_ab": Form(
            "S({label})=SNSDEF/PROBE,INDEX,POL,{A},{B},0,0,1,{standoff},0.0",
            "assumed",
            "public probe form; the laser's standoff as stylus length, tip diameter 0",
        ),
        "sensor_vec": Form(
            "S({label})=SNSDEF/PROBE,INDEX,VEC,{ni},{nj},{nk},{oi},{oj},{ok},{standoff},0.0",
            "assumed",
            "probe form with the sensor axis -a and the triangulation direction o",
        ),
    },
    table_range="-180..180",
)

#: Dialects by name, for ``gearsight export --dialect``.
DIALECTS: dict[str, Dialect] = {d.name: d for d in (DEFAULT_DIALECT, PCDMIS_DIALECT)}


def get_dialect(name: str) -> Dialect:
    """The dialect called ``name``; InputError naming ``--dialect`` otherwise."""
    try:
        return DIALECTS[name]
    except KeyError:
        raise InputError(
            "--dialect", f"unknown dialect {name!r}; use one of {', '.join(DIALECTS)}"
        ) from None


def _rot(v: NDArray[np.float64], angle: float) -> NDArray[np.float64]:
    """Rotate a 3-vector about +z by ``angle`` (rad, counter-clockwise)."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]])
