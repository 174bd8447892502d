"""One evaluation for all shipped tasks (world side): ``manualbot eval --all``.

Each task is evaluated by :func:`manualbot.sim.trials.evaluate` (its appliances and objects
placed at random within the folder's ranges, learning once per worker); the suite is a table
with one row per task — success rate, median located-part error, median placement error and
the failures counted by the stage they happened in — written with a bar chart of the success
rates into a report folder:

- ``suite.json``: every row (format ``manualbot.suite/1``), the command's settings and timings;
- ``suite.png``: success rate per task (bars), the bar the suite must reach as a line.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from manualbot.atomicio import write_text
from manualbot.errors import InvalidParameter
from manualbot.execute.stages import Progress, to_json
from manualbot.plots.figure import new_figure, save_figure
from manualbot.sim.trials import EvalResult, evaluate
from manualbot.task_folder import load_task, task_names


@dataclass
class SuiteRow:
    """One task's line of the suite table."""

    task: str
    trials: int
    successes: int
    median_part_error_m: float | None
    median_placement_error_m: float | None
    failures_by_stage: dict[str, int] = field(default_factory=dict)
    failures: list[dict[str, Any]] = field(default_factory=list)
    seconds: float = 0.0

    @property
    def success_rate(self) -> float:
        return self.successes / self.trials if self.trials else 0.0

    @classmethod
    def from_eval(cls, ev: EvalResult) -> SuiteRow:
        stages: dict[str, int] = {}
        for r in ev.results:
            if not r["success"]:
                key = r.get("stage") or "unknown"
                stages[key] = stages.get(key, 0) + 1
        return cls(ev.task, ev.trials, ev.successes, ev.median("part_error_m"), ev.median("placement_error_m"), stages,
                   ev.failures, ev.timings.get("wall", 0.0))

    def to_dict(self) -> dict[str, Any]:
        return {"task": self.task, "trials": self.trials, "successes": self.successes, "success_rate": self.success_rate,
                "median_part_error_m": self.median_part_error_m, "median_placement_error_m": self.median_placement_error_m,
                "failures_by_stage": self.failures_by_stage, "failures": self.failures, "wall_s": round(self.seconds, 2)}


def evaluate_suite(tasks: list[str] | None = None, trials: int = 50, seed: int = 0, jobs: int | None = None,
                   progress: Progress | None = None, demonstration: bool = True,
                   ray_address: str | None = None) -> list[SuiteRow]:
    """Evaluate every shipped task (or ``tasks``: names or folders) with ``trials`` trials each."""
    names = list(tasks) if tasks is not None else task_names()
    if not names:
        raise InvalidParameter("no task to evaluate (no shipped task folder found)")
    rows = []
    for k, name in enumerate(names, 1):
        spec = load_task(name)
        if progress:
            progress(f"task {k}/{len(names)}: {spec.name}, {trials} trials")
        ev = evaluate(spec, trials=trials, seed=seed, jobs=jobs, progress=progress, demonstration=demonstration,
                      ray_address=ray_address)
        rows.append(SuiteRow.from_eval(ev))
        if progress:
            progress(f"{spec.name}: {ev.successes}/{ev.trials} successes")
    return rows


def _mm(v: float | None) -> str:
    return "-" if v is None else f"{v * 1000:.1f}"


def suite_table(rows: list[SuiteRow]) -> str:
    """The suite as a text table, one row per task."""
    head = ("task", "success", "rate", "part err mm", "placement err mm", "failures by stage")
    body = [(r.task, f"{r.successes}/{r.trials}", f"{r.success_rate * 100:.1f} %", _mm(r.median_part_error_m),
             _mm(r.median_placement_error_m), ", ".join(f"{k} {v}" for k, v in sorted(r.failures_by_stage.items())) or "-")
            for r in rows]
    widths = [max(len(x[i]) for x in [head, *body]) for i in range(len(head))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(line, widths)).rstrip() for line in [head, *body]]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def suite_dict(rows: list[SuiteRow], settings: dict[str, Any]) -> dict[str, Any]:
    total = sum(r.trials for r in rows)
    return {"format": "manualbot.suite/1", "settings": settings, "tasks": [r.to_dict() for r in rows],
            "overall_success_rate": sum(r.successes for r in rows) / total if total else 0.0,
            "written": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}


def write_suite_report(out: Path, rows: list[SuiteRow], settings: dict[str, Any], bar: float = 0.95) -> dict[str, Path]:
    """Write ``suite.json`` and ``suite.png`` into ``out`` (atomically); returns their paths."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"json": out / "suite.json", "chart": out / "suite.png"}
    write_text(paths["json"], to_json(suite_dict(rows, settings)))
    fig = new_figure((1.6 + 1.3 * len(rows), 3.6))
    ax = fig.add_subplot()
    names = [r.task for r in rows]
    rates = [100 * r.success_rate for r in rows]
    bars = ax.bar(names, rates, color=["#3a7d44" if r.success_rate >= bar else "#c0392b" for r in rows])
    for b, r in zip(bars, rows):
        ax.text(b.get_x() + b.get_width() / 2, b.get_height() + 1, f"{r.successes}/{r.trials}", ha="center", fontsize=8)
    ax.axhline(100 * bar, color="0.3", linestyle="--", linewidth=1, label=f"bar {bar * 100:.0f} %")
    ax.set_ylim(0, 110)
    ax.set_xlabel("task [folder name]")
    ax.set_ylabel("success rate [%]")
    ax.set_title(f"manualbot task suite, {rows[0].trials if rows else 0} random placements per task")
    ax.legend(loc="lower right", fontsize=8)
    for label in ax.get_xticklabels():
        label.set_rotation(20)
        label.set_horizontalalignment("right")
        label.set_fontsize(8)
    save_figure(fig, paths["chart"], dpi=120)
    return paths


__all__ = ["SuiteRow", "evaluate_suite", "suite_table", "suite_dict", "write_suite_report"]
