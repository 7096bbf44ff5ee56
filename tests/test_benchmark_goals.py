"""The verdicts of ``python -m benchmarks.goals`` from given figures (no timing here:
the timed runs are the benchmark's own)."""
from __future__ import annotations

import json

from benchmarks.goals import goal_masterbench, report


def _summary(tmp_path, cases):
    p = tmp_path / "summary.json"
    p.write_text(json.dumps({"cases": [{"name": n, "masters": m} for n, m in cases.items()]}))
    return p


def test_masterbench_goal_takes_our_best_passing_variant_against_the_best_other(tmp_path):
    ok = lambda us: {"status": "pass", "us_per_step": us}  # noqa: E731
    cases = {
        "a": {"cosim-jacobi": ok(3.0), "cosim-gauss-seidel": ok(1.0), "ecos": ok(2.0),
              "libcosim": {"status": "fail", "us_per_step": 0.1}},   # a failing master does not count
        "b": {"cosim-gauss-seidel": ok(30.0), "container": ok(20.0), "ecos": ok(25.0)},
        "c": {"cosim-gauss-seidel-iterate": ok(100.0), "ecos": {"status": "not supported", "us_per_step": None}},
        "d": {"cosim-jacobi": {"status": "fail", "us_per_step": 1.0}, "ecos": ok(5.0)},  # ours fails: not judged
    }
    mb = goal_masterbench(_summary(tmp_path, cases))
    got = {c["case"]: (c["ours"], c["rival"], c["cheapest"]) for c in mb["cases"]}
    assert got == {"a": ("cosim-gauss-seidel", "ecos", True), "b": ("cosim-gauss-seidel", "container", False),
                   "c": ("cosim-gauss-seidel-iterate", None, True)}
    assert mb["met"] is False
    lines = report({"masterbench": mb})
    assert any("2 of 3 cases" in line and line.endswith("NO") for line in lines)
    assert any("<- not cheapest" in line and line.strip().startswith("b ") for line in lines)


def test_table_lines_for_the_other_goals():
    split = dict(total=0.01, setup=0.002, simulation=0.005, metrics=0.002, other=0.001, flights=100)
    res = {"testbed": [dict(stop=60.0, host=0.007, host_rows=0.015, host_init=0.0006, host_step=0.0047,
                            first=0.1, cosim=0.0088, ratio=0.0088 / 0.007, cpu=0.0088, host_cpu=0.0063)],
           "campaign": dict(rate=73.0, flights=500, split=split, split_py=split),
           "main": dict(wall=40.4, cpu=49.7, same={"results.json": True})}
    lines = report(res)
    assert lines[2].endswith("yes") and "1.26x" in lines[2]
    assert "73 flights/s" in lines[3] and lines[3].endswith("NO")
    assert "40.4 s wall" in lines[4] and lines[4].endswith("NO")
    assert any("results.json yes" in line for line in lines)
