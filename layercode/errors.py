"""The one error type the CLI turns into a clear message (standard library only)."""

from __future__ import annotations


class LayerCodeError(Exception):
    """A problem with the user's input or environment.

    ``message`` says what is wrong, ``hint`` what to do about it. The CLI prints
    ``error: <message>`` and, when given, ``hint: <hint>``, and exits with status 2.
    """

    def __init__(self, message: str, hint: str | None = None):
        super().__init__(message)
        self.message = message
        self.hint = hint

    def __str__(self) -> str:
        return self.message if not self.hint else f"{self.message} ({self.hint})"
