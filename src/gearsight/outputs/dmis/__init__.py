"""DMIS part programs from plan files (ANSI/DMIS 105, ISO 22093; ``docs/dmis.md``).

Modules: :mod:`.text` (formatting and the lexical rules), :mod:`.dialect`
(the statement table and the dialects), :mod:`.writer` (:func:`build_program`),
:mod:`.reader` (:func:`check_syntax`, :func:`parse_program`), :mod:`.results`
(the results file of a simulated run), :mod:`.sweeps` (programs of line-scan
sweep plans). This package re-exports their public names.

:func:`build_program` turns a validated plan document (``gearsight.io.plan_in``)
into a complete DMIS 5.x program: header, the rotary-table definition, sensor
definitions for every head index position used and the recall of their
calibrations, the alignment (datums from the table, tooth 1 from a reference
tooth space, :mod:`gearsight.metrology.alignment`), one table move per table
angle (one per point in a synchronised rotary scan), a nominal, a
measurement block and an ``OUTPUT`` for every point, clearance moves around
every profile, and ``ENDFIL``.

Every statement the writer emits is rendered from one table,
:data:`STATEMENTS`, through a :class:`Dialect`. The table says for each form
whether it comes from public DMIS material or is assumed (``docs/dmis.md``
says where each was looked for). To adapt
the output to a controller, copy a dialect with :func:`dataclasses.replace`
and change the forms or the conventions (sign and range of the table angle,
head B offset, coordinates turning with the table or not).

:func:`check_syntax` checks a program against the same table plus DMIS's
lexical rules (80-character lines with ``$`` continuations, 256-character
statements, labels of at most 16 characters, every statement of a known form,
balanced measurement blocks, labels defined before use). :func:`parse_program`
reads a program back into gearsight's conventions (rad, the gear frame at
omega = 0, counter-clockwise-positive omega), so that a program can be
compared with the plan it came from.

Conventions of the output (``docs/dmis.md``): lengths in mm, angles in degrees
(``UNITS/MM,ANGDEC``). Points and normals are written in the gear (part) frame
at table angle 0; the table angle is commanded separately with the table move,
and the controller is assumed to turn the part coordinate system with the
table. The ``PTMEAS`` vector points from the surface towards the sensor, i.e.
it is ``-a`` (the beam runs along ``a``). ``GOTO`` positions are those of the
sensor's measuring point (the middle of its range, one standoff along the beam
from the laser exit).
"""

from gearsight.outputs.dmis.dialect import (
    DEFAULT_DIALECT,
    DIALECTS,
    KIND_FIELDS,
    PCDMIS_DIALECT,
    STATEMENTS,
    Dialect,
    Form,
    get_dialect,
)
from gearsight.outputs.dmis.reader import (
    ParsedGoto,
    ParsedMeasurement,
    ParsedProgram,
    ParsedSensor,
    check_syntax,
    parse_program,
)
from gearsight.outputs.dmis.results import RESULT_DECIMALS, results_text, simulated_results
from gearsight.outputs.dmis.sweeps import (
    SWEEP_STATEMENTS,
    ParsedSweep,
    SweepProgram,
    build_sweep_program,
    check_sweep_syntax,
    parse_sweep_program,
)
from gearsight.outputs.dmis.text import (
    ANGLE_DECIMALS,
    COMMENT,
    DMIS_EXTENSIONS,
    LABEL_MAX,
    LENGTH_DECIMALS,
    LINE_MAX,
    STATEMENT_MAX,
    TITLE_MAX,
    VECTOR_DECIMALS,
    comment_lines,
    fmt,
    statements,
    wrap_statement,
)
from gearsight.outputs.dmis.writer import (
    ALIGN_LABELS,
    DmisProgram,
    ExportOptions,
    build_program,
    plan_digest,
    plan_labels,
    point_label,
    sensor_label,
)

__all__ = [
    "SWEEP_STATEMENTS",
    "ParsedSweep",
    "SweepProgram",
    "build_sweep_program",
    "check_sweep_syntax",
    "parse_sweep_program",
    "ANGLE_DECIMALS", "COMMENT", "DEFAULT_DIALECT", "DIALECTS", "DMIS_EXTENSIONS",
    "KIND_FIELDS", "LABEL_MAX", "LENGTH_DECIMALS", "LINE_MAX", "PCDMIS_DIALECT",
    "STATEMENTS", "STATEMENT_MAX", "TITLE_MAX", "VECTOR_DECIMALS", "Dialect",
    "DmisProgram", "ExportOptions", "Form", "ParsedGoto", "ParsedMeasurement",
    "ParsedProgram", "ParsedSensor", "build_program", "check_syntax", "comment_lines",
    "fmt", "get_dialect", "parse_program", "plan_digest", "point_label", "sensor_label",
    "statements", "wrap_statement", "ALIGN_LABELS", "RESULT_DECIMALS", "plan_labels",
    "results_text", "simulated_results",
]  # fmt: skip
