"""Report writer: ``report/index.html``, ``report/tables.md``, ``report/results.json``.

A report is a list of :class:`Section` objects, each with paragraphs,
tables and figures (PNG files under ``report/figures/``). The HTML opens in
a browser from disk (no server); ``tables.md`` holds the same tables in
Markdown; ``results.json`` every number behind them, written with sorted keys,
no timestamps and every float at 10 significant digits
(:func:`experiments.numbers.rounded`), so that the same run gives the same
bytes and a run on another machine the same numbers to 1e-9.
"""
from __future__ import annotations

import html
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

from experiments.numbers import rounded


@dataclass
class Table:
    title: str
    header: Sequence[str]
    rows: list[Sequence[Any]]
    note: str = ""


@dataclass
class Section:
    title: str
    paragraphs: list[str] = field(default_factory=list)
    tables: list[Table] = field(default_factory=list)
    figures: list[tuple[str, str]] = field(default_factory=list)  # (relative path, caption)


def fmt(v: Any, digits: int = 3) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        if not math.isfinite(v):
            return "-"
        if v != 0 and (abs(v) >= 1e4 or abs(v) < 10 ** -digits):
            return f"{v:.2e}"
        return f"{v:.{digits}f}"
    return str(v)


def _md_table(t: Table) -> str:
    lines = [f"**{t.title}**", "", "| " + " | ".join(t.header) + " |",
             "|" + "|".join("---" for _ in t.header) + "|"]
    lines += ["| " + " | ".join(fmt(c) for c in r) + " |" for r in t.rows]
    if t.note:
        lines += ["", t.note]
    return "\n".join(lines)


def _html_table(t: Table) -> str:
    head = "".join(f"<th>{html.escape(str(h))}</th>" for h in t.header)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(fmt(c))}</td>" for c in r) + "</tr>" for r in t.rows)
    note = f"<p class='note'>{html.escape(t.note)}</p>" if t.note else ""
    return f"<h3>{html.escape(t.title)}</h3><table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>{note}"


CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;max-width:1100px;margin:2em auto;
padding:0 1em;color:#222;line-height:1.45}
h1{font-size:1.7em}h2{border-bottom:1px solid #ccc;padding-bottom:.2em;margin-top:2em}h3{font-size:1.05em}
table{border-collapse:collapse;margin:.5em 0 1em;font-size:.88em}
th,td{border:1px solid #ccc;padding:.25em .6em;text-align:right}th{background:#f3f3f3}
td:first-child,th:first-child{text-align:left}
figure{margin:1em 0}figure img{max-width:100%;border:1px solid #eee}figcaption{font-size:.85em;color:#555}
.note{font-size:.85em;color:#555}nav a{margin-right:1em}
"""


def write_report(out_dir: Path, title: str, intro: str, sections: list[Section], results: dict) -> dict[str, Path]:
    out_dir.mkdir(parents=True, exist_ok=True)
    # results.json: sorted keys, 10 significant digits (summation order cannot move them), no time stamps
    rj = out_dir / "results.json"
    rj.write_text(json.dumps(rounded(results), indent=1, sort_keys=True, allow_nan=False,
                             default=_json_default) + "\n")
    md = [f"# {title}", "", intro, ""]
    for s in sections:
        if not s.tables:
            continue
        md += [f"## {s.title}", ""]
        for t in s.tables:
            md += [_md_table(t), ""]
    (out_dir / "tables.md").write_text("\n".join(md))
    nav = "".join(f"<a href='#s{i}'>{html.escape(s.title)}</a>" for i, s in enumerate(sections))
    parts = [f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
             f"<style>{CSS}</style></head><body><h1>{html.escape(title)}</h1><p>{intro}</p><nav>{nav}</nav>"]
    for i, s in enumerate(sections):
        parts.append(f"<h2 id='s{i}'>{html.escape(s.title)}</h2>")
        parts += [f"<p>{p}</p>" for p in s.paragraphs]
        parts += [_html_table(t) for t in s.tables]
        for src, cap in s.figures:
            parts.append(f"<figure><img src='{html.escape(src)}' alt='{html.escape(cap)}'>"
                         f"<figcaption>{html.escape(cap)}</figcaption></figure>")
    parts.append("<p class='note'>Machine-readable numbers: <a href='results.json'>results.json</a>; "
                 "tables in Markdown: <a href='tables.md'>tables.md</a>.</p></body></html>")
    (out_dir / "index.html").write_text("\n".join(parts))
    return {"html": out_dir / "index.html", "md": out_dir / "tables.md", "json": rj}


def _json_default(o: Any) -> Any:
    import numpy as np

    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON-able: {type(o).__name__}")
