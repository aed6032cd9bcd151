"""The error family of riskltl.

Every error raised for bad user input subclasses a built-in exception, so callers
may catch either the specific riskltl error or the built-in one.

Examples
--------
>>> issubclass(SpecError, ValueError)
True
"""

from __future__ import annotations

__all__ = [
    "RiskLTLError",
    "SpecError",
    "FragmentError",
    "ModelError",
    "ScenarioError",
    "SolverError",
    "MissingExtraError",
]


class RiskLTLError(Exception):
    """Base class of every error riskltl raises on purpose."""


class SpecError(RiskLTLError, ValueError):
    """A formula is malformed.

    Parameters
    ----------
    message
        What was expected and what arrived.
    formula
        The formula text, if known.
    column
        0-based column of the offending character in ``formula``.
    """

    def __init__(self, message: str, formula: str | None = None, column: int | None = None):
        self.formula = formula
        self.column = column
        self.reason = message
        text = message
        if formula is not None:
            text += f"\n  {formula}"
            if column is not None:
                text += "\n  " + " " * column + "^"
        super().__init__(text)


class FragmentError(SpecError):
    """A formula lies outside the fragment (safety / co-safe) it is used as."""


class ModelError(RiskLTLError, ValueError):
    """An MDP, Markov chain, labelling or model file is inconsistent."""


class ScenarioError(RiskLTLError, ValueError):
    """A scenario file is malformed: names the file and the key path."""

    def __init__(self, message: str, file: str | None = None, key: str | None = None):
        self.file = file
        self.key = key
        where = ""
        if file is not None:
            where += f"{file}: "
        if key is not None:
            where += f"[{key}] "
        super().__init__(where + message)


class SolverError(RiskLTLError, RuntimeError):
    """An LP solver failed for a reason other than infeasibility."""


class MissingExtraError(RiskLTLError, ImportError):
    """An optional dependency (a pip extra such as ``riskltl[highway]``) is not installed."""
