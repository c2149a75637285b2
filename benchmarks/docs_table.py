"""Put a benchmark's Markdown table into a docs page, between its benchmark markers."""

from __future__ import annotations

from pathlib import Path

DOCS = Path(__file__).parents[1] / "docs"
BEGIN, END = "<!-- benchmark:begin -->", "<!-- benchmark:end -->"


def write_table(page: str, table: str) -> None:
    """Replace what stands between the markers of ``docs/<page>`` with ``table``."""
    doc = DOCS / page
    head, rest = doc.read_text().split(BEGIN)
    _, tail = rest.split(END)
    doc.write_text(f"{head}{BEGIN}\n{table}\n{END}{tail}")
