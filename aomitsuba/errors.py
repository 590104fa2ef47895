"""User-facing errors: the CLI prints them as one line and exits non-zero (no traceback)."""

from __future__ import annotations


class AomitsubaError(Exception):
    """A problem with the user's input or environment. The message names the file and the problem."""


class ParameterError(AomitsubaError, ValueError):
    """An estimator or setting given an impossible value: a ``ValueError`` (what scikit-learn
    raises for bad parameters, so ``GridSearchCV`` and friends treat it as one) that the CLI
    still prints as one line."""


def file_error(path, problem: str, line: int | None = None) -> AomitsubaError:
    """Build an error that names the file (and line, where known): ``path:line: problem``."""
    where = f"{path}:{line}" if line is not None else f"{path}"
    return AomitsubaError(f"{where}: {problem}")


class Note(UserWarning):
    """Something the user should know about their input that is not an error (e.g. weights that
    were normalized); the CLI prints it as one ``aomitsuba: note:`` line."""
