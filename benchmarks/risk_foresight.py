"""How far ahead does the world model see a collision? Its k-step predictions before real collisions, with the
actions the driver really took and with the first action held, against what then happened.

For every decision step 0.5-2 s before a collision, the world model rolls k = 1..4 steps from the real state
(mixture mean, top level) twice: with the actions the driver actually took next ("true actions", what the
model could see at best) and with the current action held (what the overlay and the shield use). Reported per
lead time: the median nearest-sector distance the model predicts k steps ahead against the real one, and the
median cost probability ĉ at the step that contains the collision. If the true-action rollout also misses the
contact, the gap is the dynamics model's, not the held-action reading's.

`--one-step` instead measures the model's one-step error of each sector's distance over all transitions,
split by whether the sector keeps the same road user from one step to the next (the observation refills a
sector with its soonest road user), against "no change" (persistence): whether slot refilling is what the
model cannot learn.

    python benchmarks/risk_foresight.py --checkpoint gtr2l/pretrained/left-turn.pt --driver agent --episodes 120 \
        --seed-base 31000000 --out benchmarks/results/risk_quality/foresight-s1.md
    python benchmarks/risk_foresight.py --checkpoint gtr2l/pretrained/left-turn.pt --one-step --episodes 60
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

K = 4  # rollout steps (2 s at the 0.5 s decision interval)


def distances_m(obs: np.ndarray, sem) -> np.ndarray:
    """Metres to each sector's road user (the sensor range where none), per row: StateSemantics.distances_m."""
    import torch

    return sem.distances_m(torch.as_tensor(np.asarray(obs), dtype=torch.float64)).numpy()


def nearest_distance(obs: np.ndarray, sem) -> np.ndarray:
    """Metres to the nearest observed road user per row (sensor_range where none)."""
    return distances_m(obs, sem).min(axis=-1)


def rollout(wm, obs0: np.ndarray, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean-state rollout of len(actions) steps from obs0: predicted states [k, D] and costs [k]."""
    import torch

    states, costs = [], []
    s = torch.as_tensor(obs0, dtype=torch.float32)
    with torch.no_grad():
        for a in actions:
            p = wm.predict(s, torch.as_tensor(a, dtype=torch.float32))
            costs.append(float(p.cost))
            s = p.next_obs
            states.append(s.numpy().copy())
    return np.array(states), np.array(costs)


def sector_ids(frame, spec) -> list[str | None]:
    """The id of the road user in each sector of this frame's observation (None: empty)."""
    from gtr2l.scenarios.observation import sector_users

    return [
        None if hit is None else frame.actors[hit[0]].id
        for hit in sector_users(frame, spec.sector_choice, spec.sector_band)
    ]


def play(env, agent, driver: str, seed: int, spec=None):
    """One episode: observations [T+1, D], actions [T, A], the decision step of the collision (or None) and,
    with `spec`, each observation's sector occupants."""
    from gtr2l.training.evaluate import make_policy

    policy = agent if driver == "agent" else make_policy(driver, env, None, shield=False)
    obs, info = env.reset(seed=seed)
    observations, actions = [obs], []
    occupants = [sector_ids(info["frame"], spec)] if spec is not None else []
    while True:
        act = agent.act(obs, deterministic=True) if driver == "agent" else policy(obs, info["frame"])
        obs, _, terminated, truncated, info = env.step(act)
        actions.append(np.asarray(act, dtype=np.float32).reshape(-1))
        observations.append(obs)
        if spec is not None:
            occupants.append(sector_ids(info["frame"], spec))
        if terminated or truncated:
            hit = (len(actions) - 1) if info.get("collision") else None
            return np.array(observations), np.array(actions), hit, occupants


def one_step_table(env, agent, spec, driver: str, seeds: list[int]) -> str:
    """Median |error| (m) of the predicted next distance per sector, same road user vs refilled, vs persistence."""
    import torch
    from tqdm import tqdm

    sem = agent.world_model.semantics
    cases: dict[str, list[tuple[float, float]]] = {
        "same road user, closing": [],
        "same road user": [],
        "refilled": [],
        "same road user, the last 1 s before a collision": [],
        "refilled, the last 1 s before a collision": [],
    }
    for seed in tqdm(seeds, desc=f"{driver} one-step", unit="ep"):
        obs, acts, hit, occ = play(env, agent, driver, seed, spec)
        with torch.no_grad():
            pred = agent.world_model.predict(obs[:-1], acts).next_obs.numpy()
        now, nxt, got = [distances_m(x, sem) for x in (obs[:-1], obs[1:], pred)]
        for t in range(len(acts)):
            for k in range(len(sem.distance_indices)):
                a, b = occ[t][k], occ[t + 1][k]
                if a is None and b is None:
                    continue
                err = (abs(got[t, k] - nxt[t, k]), abs(now[t, k] - nxt[t, k]))  # model, persistence
                late = hit is not None and t >= hit - 1  # the last two decision steps before the contact
                if a == b:
                    cases["same road user"].append(err)
                    if nxt[t, k] < now[t, k] - 0.5:
                        cases["same road user, closing"].append(err)
                    if late:
                        cases["same road user, the last 1 s before a collision"].append(err)
                else:
                    cases["refilled"].append(err)
                    if late:
                        cases["refilled, the last 1 s before a collision"].append(err)
    lines = [
        "| case | transitions | model median abs error (m) | persistence median abs error (m) | model 90th pct (m) |",
        "|---|---:|---:|---:|---:|",
    ]
    for name, errs in cases.items():
        if errs:
            e = np.array(errs)
            lines.append(
                f"| {name} | {len(e)} | {np.median(e[:, 0]):.2f} | {np.median(e[:, 1]):.2f} | {np.quantile(e[:, 0], 0.9):.2f} |"
            )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    import torch
    from tqdm import tqdm

    from gtr2l.agents import load_agent
    from gtr2l.scenarios import get_spec, make_env

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--checkpoint", required=True)
    p.add_argument("--driver", default="agent", choices=("agent", "idm"))
    p.add_argument("--episodes", type=int, default=120)
    p.add_argument("--seed-base", type=int, default=31_000_000)
    p.add_argument("--one-step", action="store_true", help="one-step distance errors by sector occupancy instead")
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    agent = load_agent(args.checkpoint)
    spec = get_spec(agent.scenario)
    sem = agent.world_model.semantics
    env = make_env(spec.name)
    if args.one_step:
        try:
            table = one_step_table(env, agent, spec, args.driver, [args.seed_base + i for i in range(args.episodes)])
        finally:
            env.close()
        text = (
            f"{spec.name}, {args.driver} driving, {args.episodes} episodes (seeds {args.seed_base:,} + i); "
            f"{args.checkpoint}; one-step distance of each occupied sector (metres)\n\n{table}\n"
        )
        print(text)
        if args.out is not None:
            args.out.write_text(text)
        return 0
    rows: dict[int, list] = {lead: [] for lead in (1, 2, 3, 4)}  # lead in decision steps (0.5 s each)
    collisions = 0
    try:
        for i in tqdm(range(args.episodes), desc=f"{args.driver} episodes", unit="ep"):
            obs, acts, hit, _ = play(env, agent, args.driver, args.seed_base + i)
            if hit is None:
                continue
            collisions += 1
            for lead in rows:
                t = hit - lead + 1  # the collision happens within the step taken at decision step `hit`
                if t < 0:
                    continue
                true_acts = acts[t : hit + 1][:K]
                held = np.repeat(acts[t][None], len(true_acts), axis=0)
                s_true, c_true = rollout(agent.world_model, obs[t], true_acts)
                s_held, c_held = rollout(agent.world_model, obs[t], held)
                k = len(true_acts)  # the step that contains the collision
                real = nearest_distance(obs[t + k], sem)
                rows[lead].append(
                    (
                        nearest_distance(obs[t], sem),
                        real,
                        nearest_distance(s_true[k - 1], sem),
                        nearest_distance(s_held[k - 1], sem),
                        c_true[k - 1],
                        c_held[k - 1],
                        c_true.max(),
                        c_held.max(),
                    )
                )
    finally:
        env.close()
    lines = [
        f"{spec.name}, {args.driver} driving, {args.episodes} episodes (seeds {args.seed_base:,} + i), {collisions} "
        f"collisions; {args.checkpoint}. Medians over the collisions; distances to the nearest observed road user.",
        "",
        "| lead (s) | collisions | now (m) | real at contact (m) | predicted, true actions (m) | predicted, held action"
        " (m) | ĉ at the contact step, true actions | ĉ, held | max ĉ on the path, true | max ĉ, held |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for lead, r in rows.items():
        if not r:
            continue
        m = np.median(np.array(r), axis=0)
        lines.append(
            f"| {0.5 * (lead - 1):.1f}-{0.5 * lead:.1f} | {len(r)} | {m[0]:.1f} | {m[1]:.1f} | {m[2]:.1f} | {m[3]:.1f} | "
            f"{m[4]:.3f} | {m[5]:.3f} | {m[6]:.3f} | {m[7]:.3f} |"
        )
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
