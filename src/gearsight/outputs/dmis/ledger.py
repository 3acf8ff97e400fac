"""The bookkeeping both DMIS checkers share.

:func:`gearsight.outputs.dmis.check_syntax` (point programs) and
:func:`gearsight.outputs.dmis.sweeps.check_sweep_syntax` (line-scan sweeps)
check different statements, but the same rules about every statement's text,
``DMISMN`` first, labels defined once and before use, only calibrated sensors
selected, ``MEAS`` ... ``ENDMES`` blocks, ``OUTPUT`` of every measured feature
and ``ENDFIL`` last. :class:`ProgramLedger` holds that state and
writes those problems, each as ``"line N: ..."`` or ``"end of file: ..."``.
"""

from __future__ import annotations

import re
from collections import defaultdict
from dataclasses import dataclass, field

from gearsight.outputs.dmis.dialect import _LABELS, _QUOTED
from gearsight.outputs.dmis.text import LABEL_MAX, STATEMENT_MAX

_LABEL_FORM = re.compile(r"[A-Za-z][A-Za-z0-9_]*")


@dataclass
class ProgramLedger:
    """State of one pass over a program's statements, and its problems.

    Attributes
    ----------
    problems : list of str
        Problems found so far, in program order.
    ended : bool
        ``ENDFIL`` was seen.
    in_meas : str or None
        Label of the open ``MEAS`` block.
    in_block : int
        Measuring statements (``PTMEAS``, ``PAMEAS``) in the open block.
    actual : set of str
        Features measured (their block closed) or constructed.
    output : set of str
        Features reported by an ``OUTPUT``.
    defined : dict of str to set of str
        Labels defined, by prefix (``F``, ``S``, ``RT``, ...).
    recalled : set of str
        Sensors recalled as calibrated (``RECALL/SA``).
    selected, turned : bool
        A sensor was selected; the table was turned.
    """

    problems: list[str] = field(default_factory=list)
    ended: bool = False
    in_meas: str | None = None
    in_block: int = 0
    actual: set[str] = field(default_factory=set)
    output: set[str] = field(default_factory=set)
    defined: defaultdict[str, set[str]] = field(default_factory=lambda: defaultdict(set))
    recalled: set[str] = field(default_factory=set)
    selected: bool = False
    turned: bool = False
    _first: bool = True

    def text(self, where: str, st: str) -> None:
        """Check one statement's length and labels, and that it is before ``ENDFIL``."""
        if len(st) > STATEMENT_MAX:
            self.problems.append(f"{where}: statement of {len(st)} characters, more than 256")
        for lab in _LABELS.findall(_QUOTED.sub("''", st)):
            if len(lab) > LABEL_MAX:
                self.problems.append(
                    f"{where}: label {lab!r} longer than {LABEL_MAX} characters"
                )
            if not _LABEL_FORM.fullmatch(lab):
                self.problems.append(f"{where}: label {lab!r} is not letters, digits and '_'")
        if self.ended:
            self.problems.append(f"{where}: statement after ENDFIL")

    def unknown(self, where: str, st: str) -> None:
        """A statement that matches no form."""
        self.problems.append(f"{where}: unknown statement {st[:60]!r}")
        self._first = False

    def order(self, where: str, kind: str) -> None:
        """``DMISMN`` (kind ``"header"``) first, and only there."""
        if self._first and kind != "header":
            self.problems.append(f"{where}: the program must start with DMISMN")
        if not self._first and kind == "header":
            self.problems.append(f"{where}: DMISMN is not the first statement")
        self._first = False

    def define(self, where: str, prefix: str, label: str) -> None:
        """A definition ``prefix(label)=...``: each label once per prefix."""
        if label in self.defined[prefix]:
            self.problems.append(f"{where}: {prefix}({label}) defined twice")
        self.defined[prefix].add(label)

    def recall(self, where: str, label: str) -> None:
        """``RECALL/SA(label)``: of a sensor defined before."""
        if label not in self.defined["S"]:
            self.problems.append(f"{where}: SA({label}) recalled before its SNSDEF")
        self.recalled.add(label)

    def select(self, where: str, label: str) -> None:
        """``SNSLCT/SA(label)``: only of a sensor recalled as calibrated."""
        if label not in self.recalled:
            self.problems.append(
                f"{where}: sensor SA({label}) selected before it was recalled "
                "(only calibrated sensors may be selected)"
            )
        self.selected = True

    def turn(self, where: str, label: str) -> None:
        """``ROTAB/RT(label),...``: of a table defined before."""
        if label not in self.defined["RT"]:
            self.problems.append(f"{where}: table RT({label}) moved before its ROTDEF")
        self.turned = True

    def open_block(self, label: str) -> None:
        """A ``MEAS`` statement of feature ``label`` (nesting is the caller's check)."""
        self.in_meas, self.in_block = label, 0

    def close_block(self, where: str, block: str) -> None:
        """``ENDMES``: the block must be open and hold exactly one measuring statement.

        ``block`` names the block's form in the message, e.g.
        ``"MEAS/POINT,F({}),1 has {} PTMEAS"`` formatted with label and count.
        """
        if self.in_meas is None:
            self.problems.append(f"{where}: ENDMES without MEAS")
        else:
            if self.in_block != 1:
                self.problems.append(f"{where}: " + block.format(self.in_meas, self.in_block))
            self.actual.add(self.in_meas)
        self.in_meas = None

    def report(self, where: str, label: str) -> None:
        """``OUTPUT/FA(label)``: only of a feature already measured."""
        if label not in self.actual:
            self.problems.append(f"{where}: OUTPUT of FA({label}) before it was measured")
        self.output.add(label)

    def finish(self, noun: str) -> list[str]:
        """The end-of-file checks; ``noun`` names a feature, e.g. ``"measured feature"``."""
        if self.in_meas is not None:
            self.problems.append(f"end of file: the MEAS block of {self.in_meas} is not closed")
        silent = sorted(self.actual - self.output)
        if silent:
            self.problems.append(
                f"end of file: {len(silent)} {noun}(s) never output, e.g. FA({silent[0]})"
            )
        if not self.ended:
            self.problems.append("end of file: no ENDFIL")
        return self.problems
