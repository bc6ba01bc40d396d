"""Reference check of our SAC core against Stable-Baselines3's SAC on gymnasium Pendulum-v1.

Same hyperparameters (lr 3e-4 for actor, critics and temperature, batch 64, γ 0.99, target keep 0.995 = SB3
tau 0.005, 256x256 networks, automatic entropy with target -1, one gradient step per environment step,
100 random warm-up steps), same step budget, 3 seeds each, run side by side in one process on one thread.
Reported: the final return (mean of 10 deterministic evaluation episodes on fresh seeds after training) and
updates per second (gradient steps / wall time of the whole training run, environment included, for both).

    .venv/bin/python benchmarks/sac_vs_sb3.py [--steps 12000] [--seeds 3]

Needs the benchmark-only dependency: pip install -e '.[bench]'.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from gtr2l.agents.sac import SACAgent, SACConfig  # noqa: E402

LR, BATCH, GAMMA, KEEP, WARMUP, HIDDEN = 3e-4, 64, 0.99, 0.995, 100, (256, 256)
EVAL_EPISODES = 10


def evaluate(policy, seed: int) -> float:
    """Mean undiscounted return of the deterministic policy over EVAL_EPISODES fresh episodes."""
    env = gym.make("Pendulum-v1")
    returns = []
    for ep in range(EVAL_EPISODES):
        obs, _ = env.reset(seed=10_000 + 100 * seed + ep)
        done, total = False, 0.0
        while not done:
            obs, r, term, trunc, _ = env.step(policy(obs))
            total += float(r)
            done = term or trunc
        returns.append(total)
    env.close()
    return float(np.mean(returns))


def run_ours(seed: int, steps: int) -> tuple[float, float]:
    torch.manual_seed(seed)
    env = gym.make("Pendulum-v1")
    high = env.action_space.high
    cfg = SACConfig(
        hidden_sizes=HIDDEN,
        actor_lr=LR,
        critic_lr=LR,
        alpha_lr=LR,
        gamma=GAMMA,
        tau=KEEP,
        batch_size=BATCH,
        buffer_size=steps,
        learning_starts=WARMUP,
    )
    agent = SACAgent(env.observation_space.shape[0], env.action_space.shape[0], cfg, seed=seed)
    obs, _ = env.reset(seed=seed)
    t0 = time.perf_counter()
    for _ in range(steps):
        a = agent.explore(obs)
        next_obs, r, term, trunc, _ = env.step(a * high)
        agent.observe(obs, a, r, 0.0, next_obs, term)
        agent.step_updates()
        obs = next_obs if not (term or trunc) else env.reset()[0]
    wall = time.perf_counter() - t0
    env.close()
    ret = evaluate(lambda o: agent.act(o, deterministic=True) * high, seed)
    return ret, agent.total_updates / wall


def run_sb3(seed: int, steps: int) -> tuple[float, float]:
    from stable_baselines3 import SAC

    env = gym.make("Pendulum-v1")
    model = SAC(
        "MlpPolicy",
        env,
        learning_rate=LR,
        buffer_size=steps,
        learning_starts=WARMUP,
        batch_size=BATCH,
        tau=1.0 - KEEP,
        gamma=GAMMA,
        train_freq=1,
        gradient_steps=1,
        ent_coef="auto",
        target_entropy="auto",
        policy_kwargs={"net_arch": list(HIDDEN)},
        seed=seed,
        device="cpu",
        verbose=0,
    )
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps)
    wall = time.perf_counter() - t0
    updates = model._n_updates
    env.close()
    ret = evaluate(lambda o: model.predict(o, deterministic=True)[0], seed)
    return ret, updates / wall


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=12_000, help="environment steps per run")
    parser.add_argument("--seeds", type=int, default=3)
    args = parser.parse_args()
    torch.set_num_threads(1)
    try:
        import stable_baselines3  # noqa: F401
    except ImportError:
        print("error: stable-baselines3 is not installed; run: pip install -e '.[bench]'", file=sys.stderr)
        return 2
    rows = {"ours": [], "sb3": []}
    from tqdm import tqdm

    jobs = [(name, seed) for seed in range(args.seeds) for name in ("ours", "sb3")]
    for name, seed in tqdm(jobs, desc="Pendulum-v1 runs"):
        rows[name].append((run_ours if name == "ours" else run_sb3)(seed, args.steps))
    print(
        f"\nPendulum-v1, {args.steps} steps, {args.seeds} seeds, 1 thread; return = mean of {EVAL_EPISODES} "
        "deterministic episodes after training\n"
    )
    print("| implementation | final return, per seed | mean (std) | updates/s |")
    print("|---|---|---|---|")
    stats = {}
    for name, label in (("ours", "gtr2l SACAgent"), ("sb3", "Stable-Baselines3 SAC")):
        rets = np.array([r for r, _ in rows[name]])
        ups = np.array([u for _, u in rows[name]])
        stats[name] = (rets.mean(), ups.mean())
        print(
            f"| {label} | {', '.join(f'{r:.1f}' for r in rets)} | {rets.mean():.1f} ({rets.std():.1f}) | "
            f"{ups.mean():.0f} |"
        )
    ours, sb3 = stats["ours"], stats["sb3"]
    gap = abs(ours[0] - sb3[0]) / abs(sb3[0])
    print(f"\nreturn gap |ours - sb3| / |sb3| = {gap:.1%} (target <= 10%): {'PASS' if gap <= 0.10 else 'FAIL'}")
    print(f"update speed ours / sb3 = {ours[1] / sb3[1]:.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
