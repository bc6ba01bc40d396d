"""IDM on Scenario 6 (highway, one emergency per episode), its metrics split by the emergency that fired.

Plays the episodes of `main.py evaluate --method idm --scenario highway` (the same evaluation seeds, through the
shared `gtr2l.training.evaluate` / `metrics` code) and tabulates SR / CR / mean speed / mean |acc| per emergency
kind. Two optional comparisons on the same seeds:

- ``--drivers idm attentive``: "attentive" is the same IDM that also treats a vehicle as its leader as soon as
  that vehicle is heading into its lane (its lateral position 1 s ahead is in the lane band), i.e. it reacts at
  the start of a cut-in rather than once the car is in its lane. It shows the cut-ins are avoidable.
- ``--control``: the same seeds with the emergency switched off (``emergency="none"``), so the cut-in and stop
  rows can be read against IDM's collision rate in ordinary traffic.

    .venv/bin/python benchmarks/highway_idm_by_emergency.py --episodes 100 [--drivers idm attentive] [--control]
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from gtr2l.agents.idm import IDMDriver, idm_acceleration
from gtr2l.scenarios import get_spec, make_env
from gtr2l.scenarios.frame import Control, Frame
from gtr2l.scenarios.observation import LANE_BAND
from gtr2l.training.evaluate import episode_seeds, evaluate_policy, make_policy
from gtr2l.training.metrics import EpisodeRecord, markdown_table, summarize

SPEC = get_spec("highway")
KIND_ORDER = ("cut_in", "stop", "none")


class AttentiveIDM(IDMDriver):
    """IDM whose leader is also a vehicle ahead that will be in the ego's lane band within `horizon` seconds."""

    name = "attentive"
    horizon = 1.0  # s

    def control(self, frame: Frame) -> Control:
        p, ego = self.params, frame.ego
        c, s = math.cos(ego.heading), math.sin(ego.heading)
        lead: tuple[float, float] | None = None
        for a in frame.actors:
            rx, ry = a.x - ego.x, a.y - ego.y
            dx, dy = c * rx + s * ry, -s * rx + c * ry
            if dx <= 0.0 or dx > p.look_ahead:
                continue
            lateral_speed = a.speed * math.sin(a.heading - ego.heading)
            if abs(dy) > LANE_BAND and abs(dy + lateral_speed * self.horizon) > LANE_BAND:
                continue
            gap = dx - 0.5 * (ego.length + a.length)
            if lead is None or gap < lead[0]:
                lead = (gap, a.speed * math.cos(a.heading - ego.heading))
        v0 = p.desired_speed if p.desired_speed is not None else self.spec.v_max
        gap, dv = (None, 0.0) if lead is None else (lead[0], ego.speed - lead[1])
        acc = idm_acceleration(ego.speed, v0, gap, dv, p)
        return Control(accel=float(np.clip(acc, -self.spec.a_max, self.spec.a_max)))


def by_kind(records: list[EpisodeRecord]) -> dict[str, list[EpisodeRecord]]:
    groups: dict[str, list[EpisodeRecord]] = {}
    for r in records:
        groups.setdefault(r.extra.get("emergency", "none"), []).append(r)
    return {k: groups[k] for k in KIND_ORDER if k in groups}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--seed", type=int, default=0, help="evaluation run seed (as main.py evaluate --seeds)")
    p.add_argument("--drivers", nargs="+", default=["idm"], choices=("idm", "attentive"))
    p.add_argument("--control", action="store_true", help="also play the seeds with the emergency switched off")
    p.add_argument("--out", type=Path, default=None, help="also write the table to this Markdown file")
    args = p.parse_args()
    seeds = episode_seeds(args.seed, args.episodes)
    conditions = [("random", "one emergency")] + ([("none", "no emergency (control)")] if args.control else [])
    summaries = []
    for emergency, label in conditions:
        env = make_env("highway", emergency=emergency)
        for driver in args.drivers:
            if driver == "idm":
                policy = make_policy("idm", env, None, shield=False)
            else:
                attentive = AttentiveIDM(SPEC)
                policy = lambda obs, frame: attentive.act(frame)  # noqa: E731
            records = evaluate_policy(env, policy, seeds, desc=f"{driver}, {label}")
            groups = by_kind(records) if emergency == "random" else {"none": records}
            for kind, recs in groups.items():
                name = f"highway, {label}: {kind}" if emergency == "random" else f"highway, {label}"
                summaries.append(summarize(driver, f"{name} ({len(recs)} ep.)", {args.seed: recs}, SPEC.v_max))
            if emergency == "random":
                summaries.append(summarize(driver, f"highway, {label}: all", {args.seed: records}, SPEC.v_max))
        env.close()
    table = markdown_table(summaries)
    head = (
        f"Scenario 6, episode seeds {seeds[0]}..{seeds[-1]} (main.py evaluate run seed {args.seed}); "
        "SR/CR mean (std) over windows of 10 episodes; speed and |acc| mean (std) over episodes.\n"
    )
    print(head)
    print(table)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(head + "\n" + table + "\n")
        print(f"\nwrote {args.out}")


if __name__ == "__main__":
    main()
