"""Would the world model see a collision coming if a road user kept its slot in the state? An offline test.

`benchmarks/risk_foresight.py --one-step` found the S1 model tracks a sector's road user well but not the
sector refills that dominate the last second before a collision (a crossing road user sweeps across the ego's
sectors). This script trains two world models of the shipped agent's configuration on the same driving, one on
the scenario's observation (sectors, each refilled every step with its soonest road user) and one on a "stable
slots" state (a road user keeps the slot it was given while it stays in sensor range; free slots go to new road
users, soonest first; the same four features per slot and the same ego/goal features), and compares their risk
as a warning on the same test episodes: AUROC and AP for "collision within 2 s" of the 4-step held-action path
probability, and the share of collisions warned >= 1 s ahead at 0.2 false alarms / min (threshold set on
validation episodes). `--cost-steps k` adds sector models whose cost head learns "a collision within k decision
steps" instead of the paper's next step only. Nothing here changes the agents: it says whether changing the
state or the cost target would help.

    python benchmarks/slot_assignment.py --scenario left-turn --train-episodes 150 --val-episodes 60 \
        --test-episodes 100 --out benchmarks/results/slot_assignment_s1.md

Seeds: training 45,000,000 + i, validation 46,000,000 + i, test 47,000,000 + i per driver (IDM, the reckless
driver, the shipped agent), disjoint from every other range of the project.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

SEED_BASES = {"train": 45_000_000, "validation": 46_000_000, "test": 47_000_000}
DRIVERS = ("idm", "reckless", "agent")
STEPS = 4  # 2 s of held action


class StableSlots:
    """A road user keeps its slot while in sensor range; new ones take free slots, soonest first."""

    def __init__(self, n_slots: int):
        self.n_slots = n_slots
        self.slot_of: dict[str, int] = {}

    def reset(self) -> None:
        self.slot_of = {}

    def assign(self, frame) -> list[int | None]:
        """For each slot, the index in frame.actors of its road user (None: free)."""
        from gtr2l.scenarios.observation import SENSOR_RANGE, _soonest_key

        ego = frame.ego
        c, s = math.cos(ego.heading), math.sin(ego.heading)
        evx, evy = ego.speed * c, ego.speed * s
        in_range: dict[str, tuple[int, float]] = {}
        for i, a in enumerate(frame.actors):
            rx, ry = a.x - ego.x, a.y - ego.y
            dist = math.hypot(rx, ry)
            if dist <= SENSOR_RANGE:
                vx, vy = a.speed * math.cos(a.heading) - evx, a.speed * math.sin(a.heading) - evy
                in_range[a.id] = (i, _soonest_key(rx, ry, dist, vx, vy) if dist > 0 else 0.0)
        self.slot_of = {aid: k for aid, k in self.slot_of.items() if aid in in_range}
        free = [k for k in range(self.n_slots) if k not in self.slot_of.values()]
        for aid in sorted((a for a in in_range if a not in self.slot_of), key=lambda a: in_range[a][1]):
            if not free:
                break
            self.slot_of[aid] = free.pop(0)
        slots: list[int | None] = [None] * self.n_slots
        for aid, k in self.slot_of.items():
            slots[k] = in_range[aid][0]
        return slots


def stable_observation(frame, base_obs: np.ndarray, slots: list[int | None], spec) -> np.ndarray:
    """The scenario's observation with its six sector blocks replaced by the stable slots' road users."""
    from gtr2l.scenarios.observation import EMPTY_SECTOR, FEATURES_PER_USER, road_user_features

    ego = frame.ego
    out = base_obs.copy()
    for k, i in enumerate(slots):
        if i is None:
            block = EMPTY_SECTOR
        else:
            a = frame.actors[i]
            block = road_user_features(ego, a, math.hypot(a.x - ego.x, a.y - ego.y), spec.v_max)
        out[FEATURES_PER_USER * k : FEATURES_PER_USER * (k + 1)] = block
    return out


def collect(env, driver_name: str, driver, seeds: list[int], n_slots: int) -> list[dict]:
    """Per episode: both states [T+1, D], actions [T, A], costs [T], decision times [T], collision time."""
    from tqdm import tqdm

    episodes = []
    slots = StableSlots(n_slots)
    for seed in tqdm(seeds, desc=driver_name, unit="ep", leave=False):
        obs, info = env.reset(seed=seed)
        if hasattr(driver, "reset"):
            driver.reset(seed)
        slots.reset()
        frame = info["frame"]
        sectors, stable = [obs], [stable_observation(frame, obs, slots.assign(frame), env.scenario)]
        acts, costs, times, collision = [], [], [], None
        while True:
            act = np.asarray(driver(obs, frame), dtype=np.float32).reshape(-1)
            times.append(frame.time)
            obs, _, terminated, truncated, info = env.step(act)
            frame = info["frame"]
            acts.append(act)
            costs.append(min(1.0, float(info["cost"])))
            sectors.append(obs)
            stable.append(stable_observation(frame, obs, slots.assign(frame), env.scenario))
            if info["collision"]:
                collision = frame.time
            if terminated or truncated:
                break
        episodes.append(
            {
                "seed": seed,
                "driver": driver_name,
                "sectors": np.array(sectors),
                "stable": np.array(stable),
                "act": np.array(acts),
                "cost": np.array(costs),
                "times": np.array(times),
                "collision": collision,
                "duration": float(frame.time),
            }
        )
    return episodes


def cost_within(cost: np.ndarray, k: int) -> np.ndarray:
    """Per transition, the largest cost of it and the next k - 1 ones (k = 1: the paper's one-step label)."""
    return np.array([cost[t : t + k].max() for t in range(len(cost))])


def fit_model(agent, episodes: list[dict], state: str, max_updates: int, cost_steps: int = 1):
    """A fresh world model of the agent's configuration, fitted on these episodes' transitions of `state`;
    its cost label is a collision within `cost_steps` decision steps."""
    from gtr2l.models import WorldModel

    wm = WorldModel(agent.obs_dim, agent.act_dim, agent.world_model.semantics, agent.world_model.config)
    obs = np.concatenate([e[state][:-1] for e in episodes])
    nxt = np.concatenate([e[state][1:] for e in episodes])
    act = np.concatenate([e["act"] for e in episodes])
    cost = np.concatenate([cost_within(e["cost"], cost_steps) for e in episodes])
    wm.fit(obs, act, nxt, cost, max_updates=max_updates)
    return wm


def score_logs(wm, episodes: list[dict], state: str):
    """EpisodeLogs with the 4-step held-action path probability of `state` at every decision step."""
    import torch

    from gtr2l.training import risk_metrics as M

    logs = []
    for e in episodes:
        with torch.no_grad():
            path = wm.lookahead(e[state][:-1], e["act"], steps=STEPS).path_probability().numpy()
        logs.append(M.EpisodeLog(e["seed"], e["driver"], e["times"], {"path": path}, e["collision"], e["duration"]))
    return logs


def warning_row(val_logs, test_logs) -> dict[str, float]:
    from gtr2l.training import risk_metrics as M

    score, label = M.pooled(test_logs, "path", 2.0)
    thr = M.threshold_for_false_alarms(val_logs, "path", 0.2)
    leads = M.lead_times(test_logs, "path", thr)
    return {
        "auroc": M.auroc(score, label),
        "ap": M.average_precision(score, label),
        "warned": float(np.mean(leads >= 1.0)) if len(leads) else float("nan"),
        "fa": M.false_alarms_per_minute(test_logs, "path", thr),
        "collisions": int(len(leads)),
    }


def main(argv: list[str] | None = None) -> int:
    import torch

    from gtr2l.agents import load_agent
    from gtr2l.scenarios import get_spec, make_env
    from gtr2l.scenarios.observation import SECTORS
    from gtr2l.training.risk_quality import make_driver

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="left-turn")
    p.add_argument("--checkpoint", default=None, help="default: the shipped agent of the scenario")
    p.add_argument("--train-episodes", type=int, default=150, help="per driver")
    p.add_argument("--val-episodes", type=int, default=60, help="per driver")
    p.add_argument("--test-episodes", type=int, default=100, help="per driver")
    p.add_argument("--max-updates", type=int, default=8000)
    p.add_argument(
        "--cost-steps",
        type=int,
        nargs="*",
        default=[],
        help="also fit sector models whose cost label is a collision within k decision steps (k > 1: not the paper's)",
    )
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    torch.manual_seed(0)
    spec = get_spec(args.scenario)
    agent = load_agent(args.checkpoint or ROOT / "gtr2l" / "pretrained" / f"{spec.name}.pt", spec)
    env = make_env(spec.name)
    data: dict[str, list[dict]] = {split: [] for split in SEED_BASES}
    try:
        for name in DRIVERS:
            driver = make_driver(name, env, agent)
            for split, n in (
                ("train", args.train_episodes),
                ("validation", args.val_episodes),
                ("test", args.test_episodes),
            ):
                seeds = [SEED_BASES[split] + i for i in range(n)]
                data[split] += collect(env, name, driver, seeds, len(SECTORS))
    finally:
        env.close()
    lines = [
        f"{spec.name}: world models of the shipped agent's configuration fitted (max {args.max_updates} updates) on "
        f"{args.train_episodes} training episodes per driver ({', '.join(DRIVERS)}); thresholds for 0.2 false alarms"
        f" / min on {args.val_episodes} validation episodes per driver; reported on {args.test_episodes} test "
        "episodes per driver. Score: the 4-step held-action path probability; event: a collision within 2 s.",
        "",
        "| state | test drivers | collisions | AUROC 2 s | AP 2 s | warned >= 1 s | FA / min |",
        "|---|---|---:|---:|---:|---:|---:|",
    ]
    models = {"shipped agent's own model, sectors": (agent.world_model, "sectors")}
    for state in ("sectors", "stable"):
        torch.manual_seed(0)
        models[f"fitted here, {state}"] = (fit_model(agent, data["train"], state, args.max_updates), state)
    for k in args.cost_steps:
        torch.manual_seed(0)
        label = f"fitted here, sectors, cost = a collision within {k} steps"
        models[label] = (fit_model(agent, data["train"], "sectors", args.max_updates, cost_steps=k), "sectors")
    for label, (wm, state) in models.items():
        val, test = score_logs(wm, data["validation"], state), score_logs(wm, data["test"], state)
        for group in ("all", *DRIVERS):
            t = test if group == "all" else [lg for lg in test if lg.driver == group]
            r = warning_row(val, t)
            lines.append(
                f"| {label} | {group} | {r['collisions']} | {r['auroc']:.3f} | {r['ap']:.3f} | {r['warned']:.0%} | "
                f"{r['fa']:.2f} |"
            )
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out is not None:
        args.out.write_text(text)
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
