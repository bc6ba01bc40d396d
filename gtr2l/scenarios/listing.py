"""`main.py scenarios`: the scenarios as a Markdown table (name, gymnasium id, observation, action, flows)."""

from __future__ import annotations

import argparse

from gtr2l.scenarios.registry import SCENARIOS
from gtr2l.scenarios.spec import ScenarioSpec


def action_text(spec: ScenarioSpec) -> str:
    return "[acc, L]" if spec.lane_change else "[acc]"


def table() -> str:
    rows = [("#", "name", "env id", "obs dim", "action", "flows", "time limit [s]", "description")]
    for spec in SCENARIOS.values():
        rows.append(
            (
                f"S{spec.paper_index}",
                spec.name,
                spec.env_id,
                str(spec.obs_dim),
                action_text(spec),
                ", ".join(spec.flows),
                f"{spec.time_limit:g}",
                spec.description,
            )
        )
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    fmt = lambda r: "| " + " | ".join(c.ljust(w) for c, w in zip(r, widths)) + " |"  # noqa: E731
    lines = [fmt(rows[0]), "|" + "|".join("-" * (w + 2) for w in widths) + "|"]
    return "\n".join(lines + [fmt(r) for r in rows[1:]])


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.description = (
        "List the scenarios (flow is the `--flow` option of evaluate/train/draw-map; the first is the default)."
    )


def run(args: argparse.Namespace) -> int:
    print(table())
    return 0
