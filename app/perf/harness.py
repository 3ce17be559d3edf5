"""The performance harness: every figure in one process, each beside its target and pass/fail.

A *measure* is a function that returns figures (:class:`Figure`); :data:`MEASURES` lists them in
run order with the targets they are judged by (:class:`Target`). :func:`run` runs each one
(a measure that raises is recorded with its error and fails its figures — the harness never
stops half-way), then writes ``perf.json`` and ``perf.md`` (a markdown table, the one the README
copies). A figure whose capability is not built yet is listed with ``status: "not built"`` and
no pass/fail, so the table says what is missing rather than leaving it out.

Every figure is measured on the machine that runs the harness; ``perf.json`` records it
(CPUs, Python, platform).
"""

from __future__ import annotations

import json
import math
import os
import platform
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

#: How each target compares: the figure must be at most / at least the target value.
AT_MOST, AT_LEAST = "<=", ">="


@dataclass(frozen=True)
class Target:
    """A figure's target: ``value`` in the figure's unit, ``op`` :data:`AT_MOST` or
    :data:`AT_LEAST`; ``source``: where the target is stated (an issue, the README)."""

    value: float
    op: str
    source: str = "issue 13"

    def met(self, x: float) -> bool:
        if not math.isfinite(x):
            return False
        return x <= self.value if self.op == AT_MOST else x >= self.value

    def text(self, unit: str) -> str:
        return f"{'≤' if self.op == AT_MOST else '≥'} {self.value:g} {unit}".strip()


@dataclass
class Figure:
    """One measured figure. ``status``: ``measured``, ``failed`` (the measure raised),
    ``not built`` (the capability it times does not exist yet)."""

    key: str
    label: str
    unit: str
    value: float | None = None
    target: Target | None = None
    passed: bool | None = None
    status: str = "measured"
    reference: dict[str, Any] = field(default_factory=dict)
    note: str = ""

    def judge(self) -> Figure:
        if self.status == "measured" and self.target is not None and self.value is not None:
            self.passed = self.target.met(float(self.value))
        elif self.status == "failed" and self.target is not None:
            self.passed = False
        return self

    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out["target"] = None if self.target is None else asdict(self.target)
        out["target_text"] = None if self.target is None else self.target.text(self.unit)
        return out


@dataclass(frozen=True)
class Measure:
    """A named measure: ``run(work_dir)`` returns its figures (keys listed in ``keys`` with
    their labels, units and targets, so a measure that fails still reports what it owed)."""

    name: str
    run: Callable[[Path], dict[str, Any]]
    figures: Sequence[tuple[str, str, str, Target | None]]


def not_built(key: str, label: str, unit: str, target: Target | None, why: str) -> Figure:
    """A figure whose capability is not built yet: listed, not judged."""
    return Figure(key, label, unit, target=target, status="not built", note=why)


def _figures(m: Measure, got: dict[str, Any] | None, error: str | None) -> list[Figure]:
    out = []
    for key, label, unit, target in m.figures:
        if error is not None:
            out.append(Figure(key, label, unit, target=target, status="failed", note=error))
            continue
        value = (got or {}).get(key)
        extra = (got or {}).get(f"{key}.reference", {})
        note = (got or {}).get(f"{key}.note", "")
        out.append(
            Figure(
                key,
                label,
                unit,
                None if value is None else float(value),
                target,
                reference=dict(extra),
                note=str(note),
            )
        )
    return out


def run(
    measures: Sequence[Measure],
    out_dir: Path,
    *,
    only: Sequence[str] | None = None,
    pending: Sequence[Figure] = (),
    log: Callable[[str], None] = print,
) -> dict[str, Any]:
    """Run ``measures`` (those named in ``only``, if given) in order, in this process; write
    ``perf.json`` and ``perf.md`` to ``out_dir``; return the JSON object."""
    out_dir = Path(out_dir)
    work = out_dir / "work"
    work.mkdir(parents=True, exist_ok=True)
    figures: list[Figure] = []
    timings: dict[str, float] = {}
    t_all = time.perf_counter()
    for m in measures:
        if only and m.name not in only:
            continue
        log(f"perf: {m.name} …")
        t0 = time.perf_counter()
        got, error = None, None
        try:
            got = m.run(work / m.name)
        except Exception as exc:  # recorded; the harness goes on
            error = f"{type(exc).__name__}: {exc}"
            log(traceback.format_exc(limit=6))
        timings[m.name] = round(time.perf_counter() - t0, 2)
        figures += [f.judge() for f in _figures(m, got, error)]
        log(f"perf: {m.name} done in {timings[m.name]:.1f} s" + (f" ({error})" if error else ""))
    figures += [f.judge() for f in pending]
    judged = [f for f in figures if f.passed is not None]
    doc = {
        "machine": {
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
            "platform": platform.platform(),
            "processor": platform.processor() or platform.machine(),
        },
        "measured_at_unix_s": time.time(),
        "wall_s": round(time.perf_counter() - t_all, 2),
        "measure_wall_s": timings,
        "summary": {
            "figures": len(figures),
            "with_target": len(judged),
            "passed": sum(1 for f in judged if f.passed),
            "failed": sum(1 for f in judged if not f.passed),
            "not_built": sum(1 for f in figures if f.status == "not built"),
        },
        "figures": {f.key: f.to_dict() for f in figures},
    }
    (out_dir / "perf.json").write_text(json.dumps(doc, indent=1, allow_nan=False) + "\n")
    (out_dir / "perf.md").write_text(markdown(doc))
    return doc


def _num(x: float | None) -> str:
    if x is None:
        return "—"
    if x == 0 or 0.01 <= abs(x) < 1e6:
        return f"{x:.3g}" if abs(x) < 100 else f"{x:,.0f}"
    return f"{x:.3g}"


def markdown(doc: dict[str, Any]) -> str:
    """The figures as one markdown table (the README's performance table)."""
    m = doc["machine"]
    s = doc["summary"]
    lines = [
        f"Measured by `driftguard bench perf` on {m['cpus']} CPUs ({m['processor']}), Python "
        f"{m['python']}, in {doc['wall_s']:.0f} s: {s['passed']} of {s['with_target']} figures "
        f"with a target pass, {s['failed']} fail, {s['not_built']} not built yet.",
        "",
        "| figure | value | target | pass | note |",
        "|---|---|---|---|---|",
    ]
    for f in doc["figures"].values():
        value = "not built" if f["status"] == "not built" else _num(f["value"])
        if f["status"] == "failed":
            value = "failed"
        unit = f" {f['unit']}" if f["value"] is not None and f["unit"] else ""
        ok = {True: "yes", False: "**no**", None: "—"}[f["passed"]]
        ref = "; ".join(f"{k} {_num(v) if isinstance(v, int | float) else v}"
                        for k, v in f["reference"].items())  # fmt: skip
        note = " — ".join(x for x in (ref, f["note"]) if x).replace("|", "/").replace("\n", " ")
        lines.append(
            f"| {f['label']} | {value}{unit} | {f['target_text'] or '—'} | {ok} | {note} |"
        )
    return "\n".join(lines) + "\n"


#: The README block the table replaces (between these two lines, both kept).
README_START = "<!-- perf table: written by driftguard bench perf --readme; do not edit -->"
README_END = "<!-- end of perf table -->"


def update_readme(readme: Path, table: str) -> None:
    """Replace the block between :data:`README_START` and :data:`README_END` in ``readme``
    with ``table`` (ValueError when the markers are missing: nothing is written)."""
    text = Path(readme).read_text()
    if README_START not in text or README_END not in text:
        raise ValueError(f"{readme}: no perf-table markers ({README_START!r} … {README_END!r})")
    head, rest = text.split(README_START, 1)
    _, tail = rest.split(README_END, 1)
    Path(readme).write_text(f"{head}{README_START}\n{table.rstrip()}\n{README_END}{tail}")


__all__ = [
    "AT_LEAST",
    "AT_MOST",
    "README_END",
    "README_START",
    "Figure",
    "Measure",
    "Target",
    "markdown",
    "not_built",
    "run",
    "update_readme",
]
