"""Comparison tables for the reproduction studies: the dissertation's statement, ours, the difference."""

from __future__ import annotations

import os
from dataclasses import dataclass

from sma_opt.atomic import write_text_atomic


@dataclass(frozen=True)
class Comparison:
    """One line of a reproduction table.

    Attributes
    ----------
    quantity : str
        What is compared, with its unit.
    source : str
        Where the dissertation states it (figure, section).
    dissertation : str
        The dissertation's number or statement, as printed.
    ours : str
        Our number.
    difference : str
        Ours minus theirs, or "agrees" / "differs" for qualitative statements.
    reason : str
        Why they differ (or what the agreement rests on).
    """

    quantity: str
    source: str
    dissertation: str
    ours: str
    difference: str
    reason: str = ""


def comparison_table(rows: list[Comparison]) -> str:
    """Markdown table of ``rows``."""
    header = "| quantity | source | dissertation | ours | difference | reason |\n|---|---|---|---|---|---|\n"
    body = "".join(
        f"| {r.quantity} | {r.source} | {r.dissertation} | {r.ours} | {r.difference} | {r.reason} |\n" for r in rows
    )
    return header + body


def write_report(path: str | os.PathLike[str], title: str, intro: str, rows: list[Comparison], figures: list[str]) -> None:
    """Write a markdown report: title, intro, the table, then the figures (relative paths)."""
    parts = [f"# {title}", "", intro.strip(), "", comparison_table(rows), ""]
    parts += [f"![{name}]({name})" for name in figures]
    write_text_atomic("\n".join(parts) + "\n", path)
