"""Run a policy for episodes on fixed seeds and report the paper's metrics (`main.py evaluate`).

Evaluation seeds are fresh (offset from any training seed) and fixed per run seed, so every method, and every
human, faces the identical episodes: run seed r plays episode seeds EVAL_SEED_BASE + 1000 r + i.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Callable

import numpy as np
from tqdm import tqdm

from gtr2l.agents import METHODS
from gtr2l.errors import UserError
from gtr2l.scenarios import SCENARIOS, get_spec, make_env
from gtr2l.scenarios.env import DrivingEnv
from gtr2l.scenarios.frame import Frame
from gtr2l.training.metrics import (
    EpisodeRecord,
    EpisodeTally,
    Summary,
    markdown_table,
    summarize,
    write_csv,
    write_episodes_csv,
)

EVAL_SEED_BASE = 10_000_000
Policy = Callable[[np.ndarray, Frame], np.ndarray]  # (observation, frame) -> normalised action


def episode_seeds(run_seed: int, episodes: int) -> list[int]:
    return [EVAL_SEED_BASE + 1000 * run_seed + i for i in range(episodes)]


def run_episode(env: DrivingEnv, policy: Policy, seed: int) -> EpisodeRecord:
    """Play one episode with `policy` and return its record."""
    obs, info = env.reset(seed=seed)
    tally = EpisodeTally(seed)
    while True:
        obs, reward, terminated, truncated, info = env.step(policy(obs, info["frame"]))
        tally.add(reward, info)
        if terminated or truncated:
            return tally.record(info)


def evaluate_policy(env: DrivingEnv, policy: Policy, seeds: list[int], desc: str = "") -> list[EpisodeRecord]:
    return [run_episode(env, policy, s) for s in tqdm(seeds, desc=desc, unit="ep", leave=False)]


RULE_METHODS = ("idm", "reference")  # need no checkpoint


def make_policy(method: str, env: DrivingEnv, checkpoint: str | None, shield: bool) -> Policy:
    """IDM and the reference driver need no checkpoint; a learned method acts from its checkpoint
    (deterministic, optional risk shield)."""
    if method == "reference":
        from gtr2l.agents.reference import ReferenceDriver

        drivers: list[ReferenceDriver] = []  # built at the first step: the road map exists after a reset

        def reference(obs, frame):
            if not drivers:
                drivers.append(ReferenceDriver(env.scenario, env.road_map()))
            return drivers[0].act(frame)

        return reference
    if method == "idm":
        from gtr2l.agents.idm import IDMDriver

        idm = IDMDriver(env.scenario)
        return lambda obs, frame: idm.act(frame)
    if checkpoint is None:
        raise UserError(
            f"--method {method} needs --checkpoint FILE (a trained agent, e.g. gtr2l/pretrained/<scenario>.pt)"
        )
    from gtr2l.agents import load_agent

    agent = load_agent(checkpoint)
    if shield and hasattr(agent, "shielded_act"):
        return lambda obs, frame: agent.shielded_act(obs)[0]
    return lambda obs, frame: agent.act(obs, deterministic=True)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--method",
        default="idm",
        choices=(*RULE_METHODS, *METHODS),
        help="reference = the ground-truth gap-acceptance driver that certifies a scenario passable",
    )
    p.add_argument("--scenario", default="left-turn", help=f"one of: {', '.join(SCENARIOS)}")
    p.add_argument("--flow", default=None, help="flow option of the scenario (S1-S3: 1 or 2; S4: mixed, 1, 2)")
    p.add_argument("--episodes", type=int, default=50, help="episodes per run seed")
    p.add_argument(
        "--seeds",
        type=int,
        nargs="+",
        default=None,
        help="run seeds (default 0; with --checkpoint one per checkpoint, default 0..N-1)",
    )
    p.add_argument("--checkpoint", nargs="+", default=None, help="checkpoint file(s) of a learned method, one per seed")
    p.add_argument("--no-shield", action="store_true", help="GTR2L: act without the test-time risk shield")
    p.add_argument(
        "--csv", type=Path, default=None, help="summary CSV (default runs/eval/<method>-<scenario>-flow<f>.csv)"
    )


def run_seeds(seeds: list[int] | None, checkpoints: list[str] | None) -> list[int]:
    """The run seeds to evaluate: as given, one per checkpoint; left out, 0 (or 0..N-1 for N checkpoints)."""
    if seeds is None:
        return list(range(len(checkpoints))) if checkpoints else [0]
    if checkpoints and len(checkpoints) != len(seeds):
        raise UserError(
            f"{len(checkpoints)} checkpoint(s) but {len(seeds)} run seed(s) in --seeds; give one run "
            f"seed per checkpoint, or leave --seeds out to use 0..{len(checkpoints) - 1}"
        )
    return list(seeds)


def check_checkpoint(path: str, method: str, scenario: str) -> None:
    """The checkpoint must hold an agent of `method` trained on `scenario`; else say which it holds."""
    from gtr2l.agents import read_checkpoint

    state = read_checkpoint(path)
    held, trained_on = state.get("method"), state.get("scenario")
    if held != method:
        raise UserError(f"{path} is a {held} checkpoint, not {method}; pass --method {held} or a {method} checkpoint")
    if trained_on is not None and trained_on != scenario:
        raise UserError(
            f"{path} was trained on {trained_on}, not {scenario}; pass --scenario {trained_on} "
            f"or a checkpoint trained on {scenario}"
        )


def run(args: argparse.Namespace) -> int:
    spec = get_spec(args.scenario)
    if args.episodes < 1:
        raise UserError("--episodes must be at least 1")
    if args.checkpoint and args.method in RULE_METHODS:
        raise UserError(
            f"--method {args.method} needs no checkpoint; pass the learned method the checkpoint "
            f"holds (one of: {', '.join(METHODS)}) or leave out --checkpoint"
        )
    seeds = run_seeds(args.seeds, args.checkpoint)
    checkpoints = args.checkpoint or [None] * len(seeds)
    for path in args.checkpoint or ():
        check_checkpoint(path, args.method, spec.name)
    env = make_env(spec.name, flow=args.flow)
    try:
        records: dict[int, list[EpisodeRecord]] = {}
        for seed, ckpt in zip(seeds, checkpoints):
            policy = make_policy(args.method, env, ckpt, shield=not args.no_shield)
            records[seed] = evaluate_policy(
                env, policy, episode_seeds(seed, args.episodes), desc=f"{args.method} seed {seed}"
            )
    finally:
        env.close()
    name = f"{args.method}-{spec.name}-flow{env.flow}"
    summary: Summary = summarize(args.method, f"{spec.name} (flow {env.flow})", records, spec.v_max)
    print(markdown_table([summary]))
    out = args.csv or Path("runs") / "eval" / f"{name}.csv"
    write_csv(out, [summary])
    write_episodes_csv(out.with_name(out.stem + "-episodes.csv"), records)
    print(f"\nwrote {out} and {out.with_name(out.stem + '-episodes.csv')}")
    return 0
