"""The bookkeeping both DMIS checkers share.

:func:`gearsight.outputs.dmis.check_syntax` (point programs) and
:func:`gearsight.outputs.dmis.sweeps.check_sweep_syntax` (line-scan sweeps)
check different statements, but the same rules about every statement's text,
``DMISMN`` first, ``MEAS`` ... ``ENDMES`` blocks, ``OUTPUT`` of every measured
feature and ``ENDFIL`` last. :class:`ProgramLedger` holds that state and
writes those problems, each as ``"line N: ..."`` or ``"end of file: ..."``.
"""

from __future__ import annotations

import re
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
    """

    problems: list[str] = field(default_factory=list)
    ended: bool = False
    in_meas: str | None = None
    in_block: int = 0
    actual: set[str] = field(default_factory=set)
    output: set[str] = field(default_factory=set)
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
