"""Untrusted text (names and topics from a log or robot file) made safe to show.

A joint or topic name is whatever the log says: it may hold terminal escape sequences
(``ESC[2J`` clears the screen) or rich markup (``[bold]``); a CSV cell that starts with
``=``, ``+``, ``-`` or ``@`` is a formula to a spreadsheet.
"""

from __future__ import annotations

import math
from typing import Any

FORMULA_STARTS = ("=", "+", "-", "@", "\t", "\r")
MAX_LINE = 600  # characters of one error or warning line: the file, the problem, a quote


def clipped(text: str, limit: int = MAX_LINE) -> str:
    """``text`` cut to ``limit`` characters, saying how much was left out: a message that
    quotes a log's or file's content (a 50 MB definition, a million joint names) stays a
    line a person reads."""
    if len(text) <= limit:
        return text
    return f"{text[: limit - 40]}… ({len(text) - limit + 40} more characters)"


def printable(text: str) -> str:
    """``text`` with every non-printable character (escapes, newlines) shown escaped."""
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else c.encode("unicode_escape").decode() for c in text)


def shown(text: str) -> str:
    """``text`` for a rich console: printable, and its markup shown, not applied."""
    from rich.markup import escape

    return escape(printable(text))


def spreadsheet_safe(cell: str) -> str:
    """A CSV text cell a spreadsheet shows as text, never evaluates (OWASP: a leading ')."""
    return f"'{cell}" if cell.startswith(FORMULA_STARTS) else cell


def csv_cell(value: Any) -> Any:
    """A CSV cell: empty for None and non-finite numbers, text made spreadsheet-safe."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return ""
    return spreadsheet_safe(value) if isinstance(value, str) else value
