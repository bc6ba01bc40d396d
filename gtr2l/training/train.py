"""`main.py train`: train one method on one scenario, with a progress bar, logs, checkpoints and a resume.

    python main.py train --method gtr2l --scenario left-turn --flow 1 --episodes 1000 --seed 0
    python main.py train --resume runs/gtr2l-left-turn/seed-0-20260101-120000
    python main.py train --show-config gtr2l   # every config field, its default and what it means

A run directory ``runs/<method>-<scenario>/seed-<n>-<time>/`` holds
  config.json    what was run (method, scenario, flow, seed, episodes, the agent's full config)
  progress.csv   per window of 10 episodes: return, cost, SR, CR, VR, TNC (collisions so far) and mean losses
  latest.pt      the newest checkpoint (written every window): agent + buffers + optimisers + RNG states
  final.pt       the same at the end of training; `gtr2l.agents.load_agent` reads either
  training.png   the curves of progress.csv

Episode i of a run with seed n always plays traffic seed ``TRAIN_SEED_BASE*n + i``, and every random number
comes from generators that the checkpoint stores, so ``--resume`` continues exactly as the uninterrupted run
would have (same next rows of progress.csv), given the same thread count.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from gtr2l.agents import METHODS, agent_class, make_agent
from gtr2l.agents.sac import config_to_dict
from gtr2l.config_docs import describe
from gtr2l.errors import UserError
from gtr2l.scenarios import SCENARIOS, get_spec, make_env
from gtr2l.scenarios.env import DrivingEnv
from gtr2l.scenarios.registry import check_flow
from gtr2l.training.metrics import WINDOW, EpisodeRecord, EpisodeTally, training_windows

TRAIN_SEED_BASE = 100_000  # episode seeds of run seed n: n*TRAIN_SEED_BASE + i (evaluation uses 10,000,000+)
CHECKPOINT_NAME = "latest.pt"
FINAL_NAME = "final.pt"
PLOT_EVERY = 100  # episodes between redraws of training.png
LOSS_KEYS = (
    "critic_loss",
    "actor_loss",
    "alpha",
    "lambda",
    "model_loss",
    "barrier_loss",
    "f",
    "f_excess",
    "c_star",
    "horizon",
)  # GTR2L: f = mean constrained risk (Eq. 12 by default), f_excess = mean max(0, f - f0)


def episode_seed(run_seed: int, episode: int) -> int:
    return run_seed * TRAIN_SEED_BASE + episode


class Trainer:
    """One training run: the environment, the agent, the episode records and the run directory."""

    def __init__(
        self,
        run_dir: Path,
        method: str,
        spec,
        flow: str,
        episodes: int,
        seed: int,
        overrides: dict[str, Any] | None = None,
        env: DrivingEnv | None = None,
    ):
        self.run_dir = Path(run_dir)
        self.method, self.spec, self.flow, self.episodes, self.seed = method, spec, flow, episodes, seed
        self.overrides = dict(overrides or {})
        torch.manual_seed(seed)
        self.agent = make_agent(method, spec, self.overrides, seed=seed)
        self.env = env if env is not None else make_env(spec.name, flow=flow)
        self.records: list[EpisodeRecord] = []
        self.losses: list[dict[str, float]] = []  # per-episode mean of the update logs
        self.elapsed = 0.0  # training wall seconds before this process (resume)
        self._t0 = time.perf_counter()  # start of this process's share of the wall time

    # -- run directory ---------------------------------------------------------------------------------
    def write_config(self) -> None:
        self.run_dir.mkdir(parents=True, exist_ok=True)
        config = {
            "method": self.method,
            "scenario": self.spec.name,
            "flow": self.flow,
            "episodes": self.episodes,
            "seed": self.seed,
            "overrides": self.overrides,
            "agent_config": config_to_dict(self.agent.config),
            "torch_threads": torch.get_num_threads(),
            "command": " ".join(sys.argv),
        }
        (self.run_dir / "config.json").write_text(json.dumps(config, indent=2, default=str) + "\n")

    def checkpoint_state(self) -> dict[str, Any]:
        return {
            "agent": self.agent.state_dict(training_state=True),
            "trainer": {
                "episodes_done": len(self.records),
                "records": [asdict(r) for r in self.records],
                "losses": self.losses,
                "torch_rng": torch.get_rng_state(),
                "elapsed": self.wall_time(),
            },
        }

    def wall_time(self) -> float:
        """Training wall seconds so far, across resumes."""
        return self.elapsed + time.perf_counter() - self._t0

    def save_checkpoint(self, name: str = CHECKPOINT_NAME) -> Path:
        """Write atomically (a crash mid-write keeps the previous checkpoint)."""
        path = self.run_dir / name
        tmp = path.with_suffix(".tmp")
        state = self.checkpoint_state()
        torch.save({**state["agent"], "trainer": state["trainer"]}, tmp)
        tmp.replace(path)
        return path

    def load_checkpoint(self, path: Path) -> None:
        state = torch.load(path, map_location="cpu", weights_only=True)
        self.agent.load_state_dict(state)
        tr = state["trainer"]
        self.records = [EpisodeRecord(**r) for r in tr["records"]]
        self.losses = list(tr["losses"])
        self.elapsed = float(tr["elapsed"])
        torch.set_rng_state(tr["torch_rng"])
        self.truncate_progress(len(self.records))

    def truncate_progress(self, episodes_done: int) -> None:
        """Drop progress rows past the checkpoint (written after it by an interrupted process)."""
        path = self.run_dir / "progress.csv"
        if not path.exists():
            return
        lines = path.read_text().splitlines(keepends=True)
        keep = lines[:1] + [ln for ln in lines[1:] if float(ln.split(",", 1)[0]) <= episodes_done]
        path.write_text("".join(keep))

    # -- training --------------------------------------------------------------------------------------
    def run_episode(self, index: int) -> EpisodeRecord:
        agent, env = self.agent, self.env
        seed = episode_seed(self.seed, index)
        obs, info = env.reset(seed=seed)
        tally = EpisodeTally(seed)
        logs: list[dict[str, float]] = []
        while True:
            act = agent.explore(obs)
            try:
                next_obs, reward, terminated, truncated, step_info = env.step(act)
            except RuntimeError as err:  # the simulator gave up mid-episode: end it there, keep what was learnt
                if not tally.speeds:
                    raise
                tqdm.write(f"warning: episode {index} (seed {seed}) ended after {len(tally.speeds)} steps: {err}")
                tally.extra["env_error"] = str(err)
                break
            info = step_info
            agent.observe(obs, act, reward, info["cost"], next_obs, terminated)
            log = agent.step_updates()
            if log:
                logs.append(log)
            tally.add(reward, info)
            obs = next_obs
            if terminated or truncated:
                break
        end_log = agent.end_episode()
        merged = {k: float(np.mean([d[k] for d in logs if k in d])) for k in {k for d in logs for k in d}}
        merged.update(end_log)
        self.losses.append(merged)
        return tally.record(info)

    def train(self, progress: bool = True, stop_after: int | None = None) -> list[dict[str, float]]:
        """Train up to `self.episodes` (or `stop_after` episodes in total, to simulate an interruption);
        returns the progress rows written by this call."""
        if not (self.run_dir / "config.json").exists():
            self.write_config()
        end = self.episodes if stop_after is None else min(self.episodes, stop_after)
        start = len(self.records)
        self._t0 = time.perf_counter()
        written = []
        bar = tqdm(
            range(start, end),
            initial=start,
            total=self.episodes,
            desc=f"{self.method} {self.spec.name}",
            unit="ep",
            disable=not progress,
            dynamic_ncols=True,
        )
        for i in bar:
            self.records.append(self.run_episode(i))
            n = len(self.records)
            if n % WINDOW == 0:
                row = self.progress_row()
                self.append_progress(row)
                written.append(row)
                self.save_checkpoint()
                bar.set_postfix(
                    ret=f"{row['return']:.1f}", SR=f"{row['SR']:.1f}", CR=f"{row['CR']:.1f}", TNC=int(row["TNC"])
                )
                if n % PLOT_EVERY == 0:
                    self.plot()
        bar.close()
        if len(self.records) >= self.episodes:
            if len(self.records) % WINDOW and len(self.records) > start:  # ended mid-window: log that window too
                row = self.progress_row(partial_tail=True)
                self.append_progress(row)
                written.append(row)
            self.save_checkpoint(FINAL_NAME)
            self.save_checkpoint()
            self.plot()
        return written

    # -- logs --------------------------------------------------------------------------------------------
    def progress_row(self, partial_tail: bool = False) -> dict[str, float]:
        row = training_windows(self.records, partial_tail=partial_tail)[-1]
        recent = self.losses[-(len(self.records) % WINDOW or WINDOW) :]
        for k in LOSS_KEYS:
            vals = [d[k] for d in recent if k in d]
            if vals:
                row[k] = float(np.mean(vals))
        row["steps"] = float(sum(r.length for r in self.records))
        row["wall_s"] = round(self.wall_time(), 1)
        return row

    def append_progress(self, row: dict[str, float]) -> None:
        path = self.run_dir / "progress.csv"
        fields = ["episode", "return", "cost", "SR", "CR", "VR", "TNC", "steps", *LOSS_KEYS, "wall_s"]
        new = not path.exists()
        with path.open("a", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=fields, extrasaction="ignore")
            if new:
                w.writeheader()
            w.writerow({k: (f"{row[k]:.6g}" if isinstance(row.get(k), float) else row.get(k, "")) for k in fields})

    def plot(self) -> None:
        plot_progress(
            self.run_dir / "progress.csv",
            self.run_dir / "training.png",
            f"{self.method} on {self.spec.name} (flow {self.flow}), seed {self.seed}",
        )

    def close(self) -> None:
        self.env.close()


def read_progress(path: Path) -> list[dict[str, str]]:
    with Path(path).open() as fh:
        return list(csv.DictReader(fh))


def plot_progress(csv_path: Path, png_path: Path, title: str) -> None:
    """Training curves: return, SR/CR/VR, cost and TNC against episodes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = read_progress(csv_path)
    if not rows:
        return
    ep = [float(r["episode"]) for r in rows]
    col = lambda k: [float(r[k]) for r in rows]  # noqa: E731
    marker = "o" if len(rows) == 1 else None  # one window: a point, not an invisible line
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    axes[0].plot(ep, col("return"), marker=marker)
    axes[0].set_ylabel("episode return (window mean)")
    for k in ("SR", "CR", "VR"):
        axes[1].plot(ep, col(k), label=k, marker=marker)
    axes[1].set_ylim(-0.05, 1.05)
    axes[1].set_ylabel("rate per 10 episodes")
    axes[1].legend()
    axes[2].plot(ep, col("TNC"), color="tab:red", marker=marker)
    axes[2].set_ylabel("TNC (collisions so far)")
    for ax in axes:
        ax.set_xlabel("episode")
        ax.grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(png_path, dpi=90)
    plt.close(fig)


# -- command line --------------------------------------------------------------------------------------------
def parse_overrides(items: list[str]) -> dict[str, Any]:
    """KEY=VALUE pairs (VALUE parsed as JSON when it can be: numbers, true/false, lists)."""
    out: dict[str, Any] = {}
    for item in items:
        if "=" not in item:
            raise UserError(f"--set expects KEY=VALUE, got {item!r}")
        k, v = item.split("=", 1)
        try:
            out[k.strip()] = json.loads(v)
        except json.JSONDecodeError:
            out[k.strip()] = v
    return out


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--method", default="gtr2l", choices=list(METHODS))
    p.add_argument("--scenario", default="left-turn", help=f"one of: {', '.join(SCENARIOS)}")
    p.add_argument("--flow", default=None, help="flow option (S1-S3: 1 or 2; S4: mixed, 1, 2)")
    p.add_argument(
        "--episodes",
        type=int,
        default=None,
        help="episodes to train (default 1000; with --resume: a new total, default the run's own)",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--resume", type=Path, default=None, metavar="RUN_DIR", help="continue this run from latest.pt")
    p.add_argument("--device", default="cpu", choices=["cpu"], help="torch device (this build trains on CPU)")
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads (results are reproducible per count)")
    p.add_argument("--update-every", type=int, default=None, help="environment steps between update rounds")
    p.add_argument("--learning-starts", type=int, default=None, help="random-action steps before learning")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override an agent config field, e.g. --set batch_size=128 (repeatable); --show-config METHOD lists them",
    )
    p.add_argument(
        "--show-config",
        metavar="METHOD",
        choices=list(METHODS),
        help="list every config field of METHOD (its world model's too) with its default and what it means, then exit",
    )
    p.add_argument("--runs-dir", type=Path, default=Path("runs"))
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def new_run_dir(runs_dir: Path, method: str, scenario: str, seed: int) -> Path:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    path = runs_dir / f"{method}-{scenario}" / f"seed-{seed}-{stamp}"
    k = 1
    while path.exists():
        k += 1
        path = runs_dir / f"{method}-{scenario}" / f"seed-{seed}-{stamp}-{k}"
    return path


def resume_trainer(run_dir: Path, episodes: int | None = None, env: DrivingEnv | None = None, spec=None) -> Trainer:
    """A Trainer restored from RUN_DIR/config.json and RUN_DIR/latest.pt."""
    run_dir = Path(run_dir)
    cfg_path, ckpt = run_dir / "config.json", run_dir / CHECKPOINT_NAME
    if not cfg_path.is_file() or not ckpt.is_file():
        raise UserError(
            f"cannot resume {run_dir}: it needs config.json and {CHECKPOINT_NAME} written by `main.py train`"
        )
    cfg = json.loads(cfg_path.read_text())
    spec = spec if spec is not None else get_spec(cfg["scenario"])
    trainer = Trainer(
        run_dir, cfg["method"], spec, cfg["flow"], episodes or cfg["episodes"], cfg["seed"], cfg["overrides"], env=env
    )
    trainer.load_checkpoint(ckpt)
    if episodes and episodes != cfg["episodes"]:
        cfg["episodes"] = episodes
        cfg_path.write_text(json.dumps(cfg, indent=2, default=str) + "\n")
    return trainer


def show_config(method: str) -> str:
    """Every config field of `method` with its default and doc; for model-based methods also the
    WorldModelConfig the method builds (its own overrides applied)."""
    cls = agent_class(method)
    config = cls.Config()
    lines = [f"{method}: {type(config).__name__}; set a field with --set NAME=VALUE", *describe(config)]
    if hasattr(cls, "world_model_config"):
        agent = object.__new__(cls)  # world_model_config reads only .config: no networks need building
        agent.config = config
        lines += [
            "",
            f"world_model: WorldModelConfig as {method} builds it; set a field with "
            "--set 'world_model={\"NAME\": VALUE}'",
            *describe(agent.world_model_config()),
        ]
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    if args.show_config:
        print(show_config(args.show_config))
        return 0
    torch.set_num_threads(max(1, args.threads))
    if args.episodes is not None and args.episodes < 1:
        raise UserError("--episodes must be at least 1")
    if args.resume is not None:
        trainer = resume_trainer(args.resume, episodes=args.episodes)
    else:
        spec = get_spec(args.scenario)
        flow = check_flow(spec, args.flow)
        overrides = parse_overrides(args.set)
        if args.update_every is not None:
            overrides["update_every"] = args.update_every
        if args.learning_starts is not None:
            overrides["learning_starts"] = args.learning_starts
        run_dir = new_run_dir(args.runs_dir, args.method, spec.name, args.seed)
        trainer = Trainer(run_dir, args.method, spec, flow, args.episodes or 1000, args.seed, overrides)
    try:
        trainer.train(progress=not args.no_progress)
    finally:
        trainer.close()
    print(f"run directory: {trainer.run_dir}")
    return 0
