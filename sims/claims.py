"""One :class:`Claim` type for every claim an experiment measures: the paper's sentences on
Table I, the Panda experiments and studies, the fault experiments and the sweeps.

A claim is a statement, what was measured, the criterion fixed beside it, and a verdict in one
vocabulary, :data:`VERDICTS`: ``"holds"``, ``"FAILS"`` or ``"not comparable"``. A FAILS or a
not comparable always carries its cause (why it fails, why the measurement cannot be compared
with the paper's); a holds may carry one. Nothing is tuned to make a claim hold: the criterion
is written where the claim is made, and the verdict follows from the measured numbers.

Build claims with :func:`judge` (a verdict from a measured test) or :func:`not_comparable`;
render them with :meth:`Claim.markdown` (the report) or :meth:`Claim.text` (the console);
write them with :meth:`Claim.as_dict` (JSON: the statement under ``"claim"``, the verdict
under ``"verdict"`` and as ``"holds"`` true / false / null, and the claim's own numbers).

>>> c = judge("AIC RMSE >= 50 x u-AIC RMSE", 63.2 >= 50, "ratio 63.2", ">= 50")
>>> c.verdict, c.holds
('holds', True)
>>> print(c.text())
[holds] AIC RMSE >= 50 x u-AIC RMSE: ratio 63.2 (criterion >= 50)
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

__all__ = [
    "HOLDS",
    "FAILS",
    "NOT_COMPARABLE",
    "VERDICTS",
    "Claim",
    "judge",
    "not_comparable",
    "markdown_lines",
]

HOLDS = "holds"
FAILS = "FAILS"
NOT_COMPARABLE = "not comparable"
#: The one verdict vocabulary of every claim, report and command.
VERDICTS = (HOLDS, FAILS, NOT_COMPARABLE)
#: The cause :func:`judge` gives a FAILS whose cause nobody has found yet.
NO_CAUSE_YET = "not identified yet"


@dataclass(frozen=True)
class Claim:
    """A measured claim.

    - ``statement``: what is claimed, in the paper's words where it has them;
    - ``measured``: the measured value(s) in words, e.g. ``"AIC / u-AIC = 12.3"``;
    - ``criterion``: the test the measurement must pass, e.g. ``">= 5"`` (may be empty for a
      not comparable claim);
    - ``verdict``: one of :data:`VERDICTS`;
    - ``cause``: why (required for FAILS and not comparable);
    - ``values``: the claim's numbers by name, JSON-able (they go into :meth:`as_dict`).
    """

    statement: str
    measured: str
    criterion: str
    verdict: str
    cause: str = ""
    values: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.verdict not in VERDICTS:
            raise ValueError(f"Claim {self.statement!r}: verdict {self.verdict!r} is not one of {VERDICTS}")
        if self.verdict != HOLDS and not self.cause:
            raise ValueError(f"Claim {self.statement!r}: a {self.verdict} verdict needs its cause")

    @property
    def holds(self) -> bool | None:
        """True (holds), False (FAILS) or None (not comparable)."""
        return None if self.verdict == NOT_COMPARABLE else self.verdict == HOLDS

    def _body(self) -> str:
        criterion = f" (criterion {self.criterion})" if self.criterion else ""
        measured = f": {self.measured}" if self.measured else ""
        return f"{self.statement}{measured}{criterion}"

    def markdown(self) -> str:
        """One markdown bullet: ``- **verdict**: statement: measured (criterion ...). Cause: ...``."""
        cause = f" Cause: {_sentence(self.cause)}" if self.cause else ""
        return f"- **{self.verdict}**: {_sentence(self._body())}{cause}"

    def text(self) -> str:
        """One console line: ``[verdict] statement: measured (criterion ...); cause: ...``."""
        cause = f"; cause: {self.cause}" if self.cause else ""
        return f"[{self.verdict}] {self._body()}{cause}"

    def as_dict(self) -> dict[str, Any]:
        """The claim as a JSON-able dict: claim, measured, criterion, verdict, holds, cause and
        the values (a value named like one of those keys does not replace it)."""
        fixed = dict(
            claim=self.statement,
            measured=self.measured,
            criterion=self.criterion,
            verdict=self.verdict,
            holds=self.holds,
            cause=self.cause,
        )
        return {**dict(self.values), **fixed}


def _sentence(text: str) -> str:
    return text if text.endswith((".", "!", "?")) else text + "."


def judge(
    statement: str,
    passed: bool,
    measured: str,
    criterion: str,
    *,
    cause: str = "",
    values: Mapping[str, Any] | None = None,
) -> Claim:
    """A claim judged by its test: holds when ``passed``, else FAILS. A FAILS without a known
    ``cause`` says so (:data:`NO_CAUSE_YET`), so that the report shows what is left to explain."""
    verdict = HOLDS if passed else FAILS
    if verdict == FAILS and not cause:
        cause = NO_CAUSE_YET
    return Claim(statement, measured, criterion, verdict, cause, dict(values or {}))


def not_comparable(
    statement: str,
    cause: str,
    *,
    measured: str = "",
    criterion: str = "",
    values: Mapping[str, Any] | None = None,
) -> Claim:
    """A claim measured (or not run) under conditions the paper's criterion does not apply to;
    ``cause`` says which (fewer trials, a quick run, a simulated robot...)."""
    return Claim(statement, measured, criterion, NOT_COMPARABLE, cause, dict(values or {}))


def markdown_lines(claims: Iterable[Claim]) -> list[str]:
    """The claims as markdown bullets, one per line."""
    return [c.markdown() for c in claims]
