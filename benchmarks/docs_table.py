"""Put a benchmark's Markdown table into a docs page, between its benchmark markers."""

from __future__ import annotations

from pathlib import Path

DOCS = Path(__file__).parents[1] / "docs"


def write_table(page: str, table: str, marker: str = "benchmark") -> None:
    """Replace what stands between ``<!-- marker:begin/end -->`` of ``docs/<page>``."""
    begin, end = f"<!-- {marker}:begin -->", f"<!-- {marker}:end -->"
    doc = DOCS / page
    head, rest = doc.read_text().split(begin)
    _, tail = rest.split(end)
    doc.write_text(f"{head}{begin}\n{table}\n{end}{tail}")


def publish(table: str, page: str, marker: str, write_docs: bool) -> None:
    """Print a benchmark's table, and with ``write_docs`` put it into ``docs/<page>``."""
    print(table)
    if write_docs:
        write_table(page, table, marker)
