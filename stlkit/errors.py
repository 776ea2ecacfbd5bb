"""Every error stlkit raises for bad input, so that callers can catch one base class.

Each error knows where it happened (file, line, column) and, for text input, renders the source
line with a caret under the offending column.
"""

from __future__ import annotations

__all__ = ["StlError", "StlSyntaxError", "StlNameError", "StlTypeError", "RuleBookError", "TraceError",
           "DataError", "UsageError", "StlErrors"]


class StlError(ValueError):
    """Base of all stlkit input errors.

    `str(err)` is the full message: ``file:line:col: message``, then the source line and a caret
    when the text is known.
    """

    def __init__(self, message: str, *, file: str | None = None, line: int | None = None,
                 column: int | None = None, text: str | None = None) -> None:
        self.message = message
        self.file = file
        self.line = line
        self.column = column
        self.text = text
        super().__init__(self._render())

    def __str__(self) -> str:
        return self._render()

    def _render(self) -> str:
        where = [str(self.file) if self.file else ("<text>" if self.line else None)]
        if self.line is not None:
            where.append(str(self.line))
            if self.column is not None:
                where.append(str(self.column))
        prefix = ":".join(w for w in where if w)
        head = f"{prefix}: {self.message}" if prefix else self.message
        if self.text is None or self.line is None:
            return head
        lines = self.text.splitlines()
        if not 1 <= self.line <= len(lines):
            return head
        src = lines[self.line - 1]
        caret = " " * max((self.column or 1) - 1, 0) + "^"
        return f"{head}\n\n{src}\n{caret}"

    def located(self, *, file: str | None = None, text: str | None = None) -> "StlError":
        """The same error with a file name and source text filled in where they were missing."""
        err = type(self).__new__(type(self))
        StlError.__init__(err, self.message, file=self.file or file, line=self.line, column=self.column,
                          text=self.text if self.text is not None else text)
        return err


class StlSyntaxError(StlError):
    """The text does not follow the grammar."""


class StlNameError(StlError):
    """An unknown, duplicate, unbound or shadowed name."""


class StlTypeError(StlError):
    """A name used with the wrong number or kind of arguments, or a malformed interval."""


class RuleBookError(StlError):
    """A rule book names an unknown rule or orders rules in a cycle."""


class TraceError(StlError):
    """A trace (signals, a recording, a data file) does not fit what the formula or format needs."""


class DataError(TraceError):
    """A data file is malformed: a missing column, a non-numeric value, an inconsistency."""


class UsageError(StlError):
    """A command-line argument is wrong."""


class StlErrors(StlError):
    """Several errors of one input, reported together in source order (each keeps its own class)."""

    def __init__(self, errors: list[StlError]) -> None:
        self.errors = list(errors)
        first = self.errors[0]
        super().__init__(first.message, file=first.file, line=first.line, column=first.column, text=first.text)

    def _render(self) -> str:
        if not getattr(self, "errors", None):
            return super()._render()
        return "\n\n".join(str(e) for e in self.errors) + f"\n\n{len(self.errors)} errors"

    def located(self, *, file: str | None = None, text: str | None = None) -> "StlErrors":
        return StlErrors([e.located(file=file, text=text) for e in self.errors])
