"""The shipped agents' evaluation episodes, hashed, to show a refactor changed nothing they do.

Run it from two trees on the same seeds and compare the lines, e.g.
    git worktree add /tmp/before <commit>
    (cd /tmp/before && PYTHONPATH=/tmp/before python /path/to/benchmarks/agent_identity.py)
    python benchmarks/agent_identity.py
Each line: goals and collisions over the episodes and a sha256 over every observation and reward.
"""

from __future__ import annotations

import argparse
import hashlib

from gtr2l.agents import load_agent
from gtr2l.scenarios import make_env
from gtr2l.training.evaluate import EVAL_SEED_BASE

SCENARIOS = (("left-turn", "1"), ("crossing", "1"), ("ped-left-turn", None), ("highway", None))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=10)
    args = p.parse_args()
    for scenario, flow in SCENARIOS:
        agent = load_agent(f"gtr2l/pretrained/{scenario}.pt")
        env = make_env(scenario, flow=flow)
        digest, goals, collisions = hashlib.sha256(), 0, 0
        for seed in range(EVAL_SEED_BASE, EVAL_SEED_BASE + args.episodes):
            obs, info = env.reset(seed=seed)
            while True:
                obs, reward, terminated, truncated, info = env.step(agent.act(obs, deterministic=True))
                digest.update(obs.tobytes())
                digest.update(repr(round(float(reward), 9)).encode())
                if terminated or truncated:
                    goals += info["frame"].reached_goal
                    collisions += info["frame"].collided
                    break
        env.close()
        print(f"{scenario}: goals {goals}, collisions {collisions}, sha256 {digest.hexdigest()[:16]}", flush=True)


if __name__ == "__main__":
    main()
