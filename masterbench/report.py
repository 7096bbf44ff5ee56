"""Write the suite's results: ``summary.json`` (the issue's schema),
``summary.md`` and ``index.html`` (the case x master matrix, then one table
per case)."""
from __future__ import annotations

import html
import json
import math
from pathlib import Path

from experiments.numbers import rounded

from .masters import Master
from .suite import CaseResult

_MARK = {"pass": "pass", "fail": "FAIL", "not supported": "n/s"}


def summary(results: list[CaseResult]) -> dict:
    """``{"cases": [{"name", "masters": {master: {status, max_error, order, us_per_step, note}}}]}``
    exactly (criteria and references are in summary.md and index.html)."""
    return {"cases": [{"name": r.case.name, "masters": {m: s.to_json() for m, s in r.scores.items()}}
                      for r in results]}


def _description(case) -> str:
    """The case's description without its leading "<name>: "."""
    d = case.description
    return d[len(case.name) + 2:] if d.startswith(f"{case.name}: ") else d


def _num(x, fmt="{:.3g}") -> str:
    return "" if x is None or (isinstance(x, float) and not math.isfinite(x)) else fmt.format(x)


def _columns(results: list[CaseResult], masters: list[Master]) -> list[str]:
    used = {m for r in results for m in r.scores}
    return [m.name for m in masters if m.name in used]


def markdown(results: list[CaseResult], masters: list[Master]) -> str:
    cols = _columns(results, masters)
    lines = ["# Master benchmark", "",
             "Status per case and master (pass / FAIL / n/s = not supported; blank: the variant does not "
             "apply to the case).", "",
             "| case | " + " | ".join(cols) + " |", "|---|" + "---|" * len(cols)]
    for r in results:
        lines.append(f"| {r.case.name} | " + " | ".join(_MARK[r.scores[c].status] if c in r.scores else ""
                                                       for c in cols) + " |")
    lines += ["", "Masters:", ""]
    for m in masters:
        if m.name in cols:
            lines.append(f"- `{m.name}`: {m.description}")
    for r in results:
        lines += ["", f"## {r.case.name}: {r.case.title}", "", _description(r.case), "",
                  f"Criterion: {r.case.criterion}.  Reference: {r.case.reference_note}.  "
                  f"Steps: {', '.join(f'{h:g}' for h in r.case.steps)} s.", "",
                  "| master | status | max error | order | us/step | note |", "|---|---|---|---|---|---|"]
        for m, s in r.scores.items():
            note = s.note.replace("|", "\\|").replace("\n", " ")
            lines.append(f"| {m} | {s.status} | {_num(s.max_error)} | {_num(s.order, '{:.3f}')} | "
                         f"{_num(s.us_per_step, '{:.1f}')} | {note} |")
    return "\n".join(lines) + "\n"


_CSS = """body{font-family:sans-serif;margin:2em;max-width:80em}table{border-collapse:collapse;margin:1em 0}
td,th{border:1px solid #ccc;padding:.3em .6em;font-size:90%;vertical-align:top}
td.pass{background:#d7f5d7}td.fail{background:#f8d0d0}td.ns{background:#eee;color:#555}
th{background:#f4f4f4}.note{max-width:50em}"""


def html_page(results: list[CaseResult], masters: list[Master]) -> str:
    cols = _columns(results, masters)
    e = html.escape
    cls = {"pass": "pass", "fail": "fail", "not supported": "ns"}
    out = ["<!doctype html><html><head><meta charset='utf-8'><title>Master benchmark</title>",
           f"<style>{_CSS}</style></head><body><h1>Master benchmark</h1>",
           "<p>Each case: native (C) FMUs with an exactly known answer, an SSP system file and a stated pass "
           "criterion. n/s = not supported (the master cannot express the case; reason in the case table).</p>",
           "<table><tr><th>case</th>" + "".join(f"<th>{e(c)}</th>" for c in cols) + "</tr>"]
    for r in results:
        cells = []
        for c in cols:
            s = r.scores.get(c)
            cells.append("<td></td>" if s is None else
                         f"<td class='{cls[s.status]}' title='{e(s.note)}'>{e(_MARK[s.status])}</td>")
        out.append(f"<tr><td><a href='#{e(r.case.name)}'>{e(r.case.name)}</a></td>{''.join(cells)}</tr>")
    out.append("</table><ul>")
    for m in masters:
        if m.name in cols:
            out.append(f"<li><code>{e(m.name)}</code>: {e(m.description)}</li>")
    out.append("</ul>")
    for r in results:
        out += [f"<h2 id='{e(r.case.name)}'>{e(r.case.name)}: {e(r.case.title)}</h2>",
                f"<p>{e(_description(r.case))}</p>",
                f"<p><b>Criterion:</b> {e(r.case.criterion)}. <b>Reference:</b> {e(r.case.reference_note)}. "
                f"<b>Steps:</b> {e(', '.join(f'{h:g}' for h in r.case.steps))} s.</p>",
                "<table><tr><th>master</th><th>status</th><th>max error</th><th>order</th><th>us/step</th>"
                "<th>note</th></tr>"]
        for m, s in r.scores.items():
            out.append(f"<tr><td>{e(m)}</td><td class='{cls[s.status]}'>{e(s.status)}</td>"
                       f"<td>{_num(s.max_error)}</td><td>{_num(s.order, '{:.3f}')}</td>"
                       f"<td>{_num(s.us_per_step, '{:.1f}')}</td><td class='note'>{e(s.note)}</td></tr>")
        out.append("</table>")
    out.append("</body></html>")
    return "\n".join(out) + "\n"


def write(results: list[CaseResult], masters: list[Master], out_dir: Path) -> dict:
    data = summary(results)
    (out_dir / "summary.json").write_text(json.dumps(rounded(data), indent=1) + "\n")  # 10 significant digits
    (out_dir / "summary.md").write_text(markdown(results, masters))
    (out_dir / "index.html").write_text(html_page(results, masters))
    return data
