"""Benchmark reports: a rich table in the terminal, Markdown, and the JSON of BenchReport."""

from __future__ import annotations

import json
import math
from pathlib import Path

from rich.table import Table

from demo2robot.evaluation.bench import BenchReport, BenchResult
from demo2robot.io.atomic import atomic_output


BOLD = ("All", "Held-out")  # the headline rows: pairs without self-pairs


def _rows(result: BenchResult) -> list[tuple[str, dict[str, tuple[float, float]], int | None]]:
    """(row label, {method: (auc, err)}, pairs) for each category, then All and Held-out."""
    methods = result.report.methods
    first = next(iter(methods.values()))
    rows = []
    for cat in first.categories:
        label = f"{cat} (held out)" if cat in result.held_out else cat
        rows.append((label, {m: (r.categories[cat].auc, r.categories[cat].err) for m, r in methods.items()},
                     first.categories[cat].pairs))
    rows.append(("All", {m: (r.all.auc, r.all.err) for m, r in methods.items()}, sum(c.pairs for c in first.categories.values())))
    if result.held_out:
        rows.append(("Held-out", {m: (r.held_out.auc, r.held_out.err) for m, r in methods.items()}, None))
    if first.all_with_self is not None:  # the paper's n^2 protocol beside the headline
        n2 = sum(c.pairs + c.self_pairs for c in first.categories.values())
        rows.append(("All, n^2 (self-pairs in)", {m: (r.all_with_self.auc, r.all_with_self.err) for m, r in methods.items()}, n2))
        if result.held_out:
            rows.append(("Held-out, n^2", {m: (r.held_out_with_self.auc, r.held_out_with_self.err) for m, r in methods.items()}, None))
    return rows


def _fmt(x: float, digits: int) -> str:
    return "-" if x is None or math.isnan(x) else f"{x:.{digits}f}"


def rich_table(result: BenchResult) -> Table:
    table = Table(title=f"suite {result.report.suite}: AUC / Err per method (AUC higher is better; "
                        "Err = 100 x mean normalised geodesic error)")
    table.add_column("category")
    table.add_column("pairs", justify="right")
    for m in result.report.methods:
        table.add_column(m, justify="right")
    for label, scores, pairs in _rows(result):
        cells = [label, "" if pairs is None else str(pairs)]
        cells += [f"{_fmt(scores[m][0], 3)} / {_fmt(scores[m][1], 2)}" for m in result.report.methods]
        table.add_row(*cells, style="bold" if label in BOLD else None)
    table.add_row("s / pair", "", *[_fmt(r.sec_per_pair, 2) for r in result.report.methods.values()])
    return table


def markdown(result: BenchResult) -> str:
    methods = list(result.report.methods)
    head = "| category | pairs | " + " | ".join(f"{m} AUC | {m} Err" for m in methods) + " |"
    sep = "|" + "---|" * (2 + 2 * len(methods))
    lines = [head, sep]
    for label, scores, pairs in _rows(result):
        bold = label in BOLD
        cells = [f"**{label}**" if bold else label, "" if pairs is None else str(pairs)]
        for m in methods:
            cells += [_fmt(scores[m][0], 3), _fmt(scores[m][1], 2)]
        lines.append("| " + " | ".join(cells) + " |")
    lines.append("| s / pair | | " + " | ".join(f"{_fmt(r.sec_per_pair, 2)} | " for r in result.report.methods.values()) + "|")
    return "\n".join(lines) + "\n"


def write_text(path: str | Path, text: str) -> Path:
    path = Path(path)
    with atomic_output(path) as tmp:
        tmp.write_text(text)
    return path


def write_json(report: BenchReport, path: str | Path) -> Path:
    # NaN (no held-out category) is not JSON: written as null
    data = json.loads(report.model_dump_json())
    return write_text(path, json.dumps(data, indent=1) + "\n")
