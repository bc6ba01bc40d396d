"""`main.py risk-quality`: is the world model's risk a warning a driver could use? (issue 14)

Runs episodes of one scenario with several drivers, scores every decision step with the checkpoint's world
model and with a kinematic baseline, and reports, for "collision within 1 / 2 / 3 s": AUROC and average
precision with bootstrap intervals over episodes, a reliability diagram, the lead of the alarm before each
collision, the share of collisions warned >= 1 s ahead and false alarms per minute of collision-free driving.

Scores, all on the same decision steps and for the action the driver is about to apply (see `Scorer` and
`derive_readings`; the raw per-step columns c1..c6, f1..f6, pc1..pc6 are logged too):
  path          the paper's reading: 1 − Π(1 − ĉ_t) over the m*-step path (Eq. 11) with the action held
  calibrated    `path` through this run's isotonic calibration (validation episodes)
  f_m           f(s^m, a^m) at the end of that path (Eq. 12)
  f_one_step    f(s, a) as the app showed it before issue 14 (one step, top level only)
  path_h{k}     the path probability over a fixed k steps (k·Δt seconds) with the action held, whatever σ̂
  max_h{k}      max_t ĉ_t over those k steps;  f_h{k}: f at step k
  pi_path_h{k}  k fixed steps, the given action first and the agent's deterministic policy after it
  warning       `--warning-reading` (default path_h4) through its own calibration: the warning option
  inv_ttc       the baseline: 1 / time-to-collision from the Frame (constant velocities, boxes in the ego frame)
  inv_gap       the second kinematic baseline: 1 / the closest predicted gap (m) within 3 s, same assumptions

Seeds: validation episodes use --val-seed-base + i (default 40 000 000) and test episodes --test-seed-base + i
(default 30 000 000), disjoint from training (run_seed·100 000 + i, below 10^7), from `main.py evaluate`
(10^7 + 1000·r + i) and from the experiment grid's model-selection episodes (2·10^7 + 1000·n + i). Calibration and
every alarm threshold are fitted on the validation episodes only; everything reported is on the test ones.
Each score's alarm threshold is its lowest value with at most `--target-fa` false alarms per minute on the
validation episodes, so all scores are compared at the same false-alarm budget.
"""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from gtr2l.errors import UserError
from gtr2l.scenarios.frame import Frame
from gtr2l.scenarios.ttc import inverse_gap, inverse_ttc
from gtr2l.training import risk_metrics as M

VALIDATION_SEED_BASE = 40_000_000  # not 20 000 000: the experiment grid picks models on 20 000 000 + 1000n + i
TEST_SEED_BASE = 30_000_000
HORIZONS = (1.0, 2.0, 3.0)
CALIBRATION_HORIZON = 2.0  # the calibrated probability is of a collision within this many seconds
REPORT_SCORES = (
    "path",
    "calibrated",
    "f_m",
    "f_one_step",
    "path_h2",
    "path_h3",
    "path_h4",
    "path_h6",
    "max_h4",
    "max_h6",
    "f_h4",
    "pi_path_h2",
    "pi_path_h4",
    "pi_path_h6",
    "warning",
    "inv_ttc",
    "inv_gap",
)
DRIVERS = ("idm", "agent", "reference", "reckless")


# --- drivers --------------------------------------------------------------------------------------------------
class RecklessDriver:
    """IDM with its braking halved, a push towards speed and Gaussian noise: a driver who takes risks."""

    def __init__(self, spec, seed: int = 0, noise: float = 0.4, push: float = 0.3):
        from gtr2l.agents.idm import IDMDriver

        self.idm, self.spec, self.noise, self.push = IDMDriver(spec), spec, noise, push
        self.rng = np.random.default_rng(seed)

    def reset(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)

    def act(self, frame: Frame, obs=None) -> np.ndarray:
        a = self.idm.act(frame).astype(np.float64)
        a[0] = (a[0] * 0.5 if a[0] < 0 else a[0]) + self.push + self.noise * self.rng.standard_normal()
        return np.clip(a, -1.0, 1.0).astype(np.float32)


def make_driver(name: str, env, agent) -> Callable[[np.ndarray, Frame], np.ndarray] | None:
    """(obs, frame) -> action for a driver name; None when that driver is not available in this build."""
    spec = env.scenario
    if name == "idm":
        from gtr2l.agents.idm import IDMDriver

        idm = IDMDriver(spec)
        return lambda obs, frame: idm.act(frame)
    if name == "agent":
        return lambda obs, frame: agent.act(obs, deterministic=True)
    if name == "agent_shield":
        return lambda obs, frame: agent.shielded_act(obs)[0]
    if name == "reference":
        try:
            from gtr2l.agents.reference import ReferenceDriver
        except ImportError:
            return None
        ref = ReferenceDriver(spec, env.road_map())
        return lambda obs, frame: ref.act(frame, obs)
    if name == "reckless":
        reckless = RecklessDriver(spec)
        fn = lambda obs, frame: reckless.act(frame)  # noqa: E731
        fn.reset = reckless.reset  # type: ignore[attr-defined]
        return fn
    raise UserError(f"unknown driver {name!r}; choose from {', '.join((*DRIVERS, 'agent_shield'))}")


# --- scoring one step -----------------------------------------------------------------------------------------
LOGGED_STEPS = 6  # per-step ĉ and f of the fixed-horizon paths are logged this far (3 s at Δt = 0.5 s)


class Scorer:
    """The per-step inputs of every reading for one (obs, action, frame), from the agent's world model.

    One `lookahead` of LOGGED_STEPS steps with the action held gives ĉ_t and f_t of every step ("c1".."c6",
    "f1".."f6"); the paper's readings cut that same deterministic rollout at m* (m* comes from σ̂ of the first
    step, Eq. 11, so the first m* steps are exactly `lookahead`'s m*-step path). With `policy_paths`, a second
    rollout takes the given action first and the agent's deterministic policy after it ("pc1".."pc6"). The
    readings themselves (`path`, `f_m`, `path_h4`, ...) are derived from these columns by `derive_readings`,
    so new readings can be scored from the saved steps.npz without driving again.
    """

    def __init__(self, agent, steps: int = LOGGED_STEPS, policy_paths: bool = True):
        self.agent, self.model = agent, agent.world_model
        self.steps = max(int(steps), int(self.model.config.m_max))
        self.policy_paths = policy_paths

    def _policy(self, obs):
        return self.agent.actor(obs, True)[0]

    def __call__(self, obs: np.ndarray, action: np.ndarray, frame: Frame) -> dict[str, float]:
        import torch

        wm = self.model
        o, a = obs[None].astype(np.float32), np.clip(action, -1, 1)[None].astype(np.float32)
        held = wm.lookahead(o, a, steps=self.steps)
        out = {"m_star": float(wm.horizon(held.sigma_hat[0])[0])}
        for t in range(self.steps):
            out[f"c{t + 1}"], out[f"f{t + 1}"] = float(held.cost[t, 0]), float(held.risk[t, 0])
        if self.policy_paths:
            pol = wm.lookahead(o, a, steps=self.steps, policy=self._policy)
            for t in range(self.steps):
                out[f"pc{t + 1}"] = float(pol.cost[t, 0])
        with torch.inference_mode():
            p0 = wm.predict(o, a)  # top level only: the app's f(s, a) before issue 14
            out["f_one_step"] = float(p0.risk[0])
            out["kappa"], out["sigma_hat"] = float(p0.kappa[0]), float(p0.sigma_hat[0])
            out["aleatoric"], out["epistemic"] = float(p0.aleatoric_var[0]), float(p0.epistemic_var[0])
        out["inv_ttc"] = inverse_ttc(frame)
        out["inv_gap"] = inverse_gap(frame)
        out["nearest_m"] = min(
            (math.hypot(u.x - frame.ego.x, u.y - frame.ego.y) for u in frame.actors), default=math.inf
        )
        return out


def path_of(costs: list[np.ndarray]) -> np.ndarray:
    """1 − Π_t (1 − ĉ_t) over the given per-step columns."""
    return 1.0 - np.prod([1.0 - np.clip(c, 0.0, 1.0) for c in costs], axis=0)


def derive_readings(scores: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The readings of one episode's logged columns (see READINGS); added to `scores` in place and returned.

    paper (Eq. 11 horizon):  path = 1 − Π_{t≤m*}(1 − ĉ_t), f_m = f_{m*} (Eq. 12)
    fixed k steps, held:     path_h{k} = 1 − Π_{t≤k}(1 − ĉ_t), max_h{k} = max_{t≤k} ĉ_t, f_h{k} = f_k
    fixed k steps, policy:   pi_path_h{k} (the given action first, the agent's policy after)
    """
    steps = sum(1 for k in scores if k[0] == "c" and k[1:].isdigit())
    if not steps:
        return scores
    c = [scores[f"c{t}"] for t in range(1, steps + 1)]
    m = np.clip(scores["m_star"].astype(int), 1, steps)
    cum = np.stack([path_of(c[: t + 1]) for t in range(steps)])  # [steps, T]
    idx = np.arange(len(m))
    scores["path"] = cum[m - 1, idx]
    scores["f_m"] = np.stack([scores[f"f{t}"] for t in range(1, steps + 1)])[m - 1, idx]
    for k in range(2, steps + 1):
        scores[f"path_h{k}"] = cum[k - 1]
        scores[f"max_h{k}"] = np.max(np.stack(c[:k]), axis=0)
        scores[f"f_h{k}"] = scores[f"f{k}"]
        if f"pc{k}" in scores:
            scores[f"pi_path_h{k}"] = path_of([scores[f"pc{t}"] for t in range(1, k + 1)])
    return scores


def run_episodes(env, driver_name: str, driver, scorer: Scorer, seeds: list[int], desc: str = "") -> list[M.EpisodeLog]:
    """Play each seed with `driver`, scoring every decision step; one EpisodeLog per episode."""
    from tqdm import tqdm

    logs = []
    for seed in tqdm(seeds, desc=desc, unit="ep", leave=False):
        obs, info = env.reset(seed=seed)
        if hasattr(driver, "reset"):
            driver.reset(seed)
        frame = info["frame"]
        times, rows, collision = [], [], None
        while True:
            action = np.asarray(driver(obs, frame), dtype=np.float32)
            times.append(frame.time)
            rows.append(scorer(obs, action, frame))
            obs, _, terminated, truncated, info = env.step(action)
            frame = info["frame"]
            if info["collision"]:
                collision = frame.time
            if terminated or truncated:
                break
        scores = derive_readings({k: np.array([r[k] for r in rows]) for k in rows[0]})
        logs.append(M.EpisodeLog(seed, driver_name, np.array(times), scores, collision, float(frame.time)))
    return logs


# --- report ---------------------------------------------------------------------------------------------------
@dataclass
class Row:
    driver: str
    score: str
    episodes: int
    collisions: int
    auroc: dict[float, tuple[float, float, float]]
    ap: dict[float, tuple[float, float, float]]
    threshold: float
    median_lead: float
    warned_1s: float
    fa_per_min: float


def _pooled_stat(
    stat: Callable[[np.ndarray, np.ndarray], float], name: str, horizon: float
) -> Callable[[list[M.EpisodeLog]], float]:
    """`stat` of the pooled scores and labels of score `name` at `horizon` (what `bootstrap` resamples)."""
    return lambda logs: stat(*M.pooled(logs, name, horizon))


def evaluate_scores(
    logs: list[M.EpisodeLog], thresholds: dict[str, float], scores: tuple[str, ...], n_boot: int
) -> list[Row]:
    rows = []
    for name in scores:
        stats_auc, stats_ap = {}, {}
        for h in HORIZONS:
            stats_auc[h] = M.bootstrap(logs, _pooled_stat(M.auroc, name, h), n_boot)
            stats_ap[h] = M.bootstrap(logs, _pooled_stat(M.average_precision, name, h), n_boot)
        thr = thresholds[name]
        leads = M.lead_times(logs, name, thr)
        rows.append(
            Row(
                logs[0].driver if logs else "",
                name,
                len(logs),
                len(leads),
                stats_auc,
                stats_ap,
                thr,
                float(np.median(leads)) if len(leads) else float("nan"),
                float(np.mean(leads >= 1.0)) if len(leads) else float("nan"),
                M.false_alarms_per_minute(logs, name, thr),
            )
        )
    return rows


def _ci(v: tuple[float, float, float]) -> str:
    return "n/a" if not np.isfinite(v[0]) else f"{v[0]:.2f} [{v[1]:.2f}, {v[2]:.2f}]"


def markdown(rows: list[Row]) -> str:
    head = (
        "| driver | score | episodes | collisions | AUROC 1 s | AUROC 2 s | AUROC 3 s | AP 1 s | AP 2 s | AP 3 s "
        "| alarm threshold | median lead (s) | warned >= 1 s | false alarms / min |"
    )
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for r in rows:
        lines.append(
            f"| {r.driver} | {r.score} | {r.episodes} | {r.collisions} | "
            + " | ".join(_ci(r.auroc[h]) for h in HORIZONS)
            + " | "
            + " | ".join(_ci(r.ap[h]) for h in HORIZONS)
            + f" | {r.threshold:.3g} | {r.median_lead:.2f} | {r.warned_1s:.0%} | {r.fa_per_min:.2f} |"
        )
    return "\n".join(lines)


TRADEOFF_BUDGETS = (0.2, 0.5, 1.0, 2.0, 5.0)  # false alarms per minute of collision-free driving


def tradeoff_markdown(
    val: list[M.EpisodeLog],
    groups: dict[str, list[M.EpisodeLog]],
    names: tuple[str, ...],
    budgets: tuple[float, ...] = TRADEOFF_BUDGETS,
) -> str:
    """Share of collisions warned >= 1 s ahead (and the false alarms / min that gave) when each score's threshold
    is set on the validation episodes for each false-alarm budget: how far the target budget is from a warning."""
    head = "| driver | score | " + " | ".join(f"budget {b:g}/min: warned >= 1 s (FA/min)" for b in budgets) + " |"
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    thr = {(n, b): M.threshold_for_false_alarms(val, n, b) for n in names for b in budgets}
    for driver, logs in groups.items():
        for n in names:
            cells = []
            for b in budgets:
                leads = M.lead_times(logs, n, thr[(n, b)])
                warned = float(np.mean(leads >= 1.0)) if len(leads) else float("nan")
                cells.append(f"{warned:.0%} ({M.false_alarms_per_minute(logs, n, thr[(n, b)]):.2f})")
            lines.append(f"| {driver} | {n} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def reliability_png(logs: list[M.EpisodeLog], names: tuple[str, ...], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 5))
    ax.plot([0, 1], [0, 1], "k:", lw=1, label="perfect")
    for name in names:
        score, label = M.pooled(logs, name, CALIBRATION_HORIZON)
        rel = M.reliability(score, label)
        ece = M.expected_calibration_error(score, label)
        ax.plot([m for _, m, _, _ in rel], [f for _, _, f, _ in rel], "o-", label=f"{name} (ECE {ece:.3f})")
    ax.set_xlabel("predicted probability (bin mean)")
    ax.set_ylabel(f"observed frequency of a collision within {CALIBRATION_HORIZON:g} s")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


# --- shield on vs off -----------------------------------------------------------------------------------------
def shield_comparison(env, agent, seeds: list[int], n_boot: int = 2000) -> dict[str, Any]:
    """CR with the shield off and on over the same seeds, and the paired difference with a bootstrap interval."""
    from gtr2l.training.evaluate import evaluate_policy
    from gtr2l.training.report import paired_difference

    off = evaluate_policy(env, lambda o, f: agent.act(o, deterministic=True), seeds, desc="shield off")
    used = [0, 0]

    def shielded(o, f):
        a, info = agent.shielded_act(o)
        used[0] += int(info["shield_used"])
        used[1] += 1
        return a

    on = evaluate_policy(env, shielded, seeds, desc="shield on")
    c_off = np.array([r.collision for r in off], dtype=float)
    c_on = np.array([r.collision for r in on], dtype=float)
    s_off = np.array([r.success for r in off], dtype=float)
    s_on = np.array([r.success for r in on], dtype=float)
    _, lo, hi = paired_difference(c_on, c_off, n_boot, np.random.default_rng(0))
    return {
        "episodes": len(seeds),
        "cr_off": float(c_off.mean()),
        "cr_on": float(c_on.mean()),
        "sr_off": float(s_off.mean()),
        "sr_on": float(s_on.mean()),
        "cr_diff": float((c_on - c_off).mean()),
        "cr_diff_ci": (float(lo), float(hi)),
        "only_off_collides": int(np.sum((c_off == 1) & (c_on == 0))),
        "only_on_collides": int(np.sum((c_off == 0) & (c_on == 1))),
        "shield_share": used[0] / max(used[1], 1),
    }


# --- command line ---------------------------------------------------------------------------------------------
def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--checkpoint", required=True, help="a GTR2L checkpoint (its world model is scored)")
    p.add_argument("--scenario", default=None, help="scenario (default: the checkpoint's)")
    p.add_argument("--flow", default=None)
    p.add_argument(
        "--drivers",
        nargs="*",
        default=list(DRIVERS),
        help=f"from {', '.join(DRIVERS)}, agent_shield; none (with --shield-episodes): only the shield "
        "comparison, with the checkpoint's own calibration",
    )
    p.add_argument(
        "--val-episodes", type=int, default=20, help="validation episodes per driver (calibration, thresholds)"
    )
    p.add_argument("--episodes", type=int, default=40, help="test episodes per driver (what is reported)")
    p.add_argument("--target-fa", type=float, default=0.2, help="false alarms per minute the thresholds are set for")
    p.add_argument("--bootstrap", type=int, default=300, help="bootstrap resamples for the intervals")
    p.add_argument(
        "--write-checkpoint",
        type=Path,
        default=None,
        help="write the checkpoint with this run's calibration and alarm threshold to this file (its shield "
        "threshold: the alarm threshold, or --shield-threshold; its shield noise: --shield-noise if given)",
    )
    p.add_argument(
        "--shield-episodes",
        type=int,
        default=0,
        help="also compare CR with the shield off / on on this many test seeds (the shield scoring the "
        "calibrated --warning-reading)",
    )
    p.add_argument(
        "--shield-threshold",
        type=float,
        default=None,
        help="shield threshold (default: the calibrated alarm threshold)",
    )
    p.add_argument(
        "--shield-first-seed",
        type=int,
        default=0,
        help="the shield comparison plays test seeds "
        "--test-seed-base + this + i (a fresh block to confirm a setting chosen on other seeds)",
    )
    p.add_argument(
        "--shield-noise",
        type=float,
        default=None,
        help="std of the shield's candidate perturbation (default: the checkpoint's shield_noise)",
    )
    p.add_argument(
        "--shield-perturb",
        choices=("all", "acceleration"),
        default=None,
        help="which action dimensions the shield's candidates perturb (default: the checkpoint's shield_perturb)",
    )
    p.add_argument(
        "--set",
        nargs="*",
        default=[],
        metavar="KEY=VALUE",
        help="world-model config overrides for this run, e.g. risk_levels=top kappa_floor=0.5",
    )
    p.add_argument(
        "--from-logs",
        type=Path,
        nargs="+",
        default=None,
        metavar="STEPS_NPZ",
        help="report (and calibrate) from the steps.npz of earlier runs instead of driving (several: "
        "their validation and test episodes are pooled; give runs on disjoint seeds)",
    )
    p.add_argument(
        "--val-seed-base",
        type=int,
        default=VALIDATION_SEED_BASE,
        help="validation (calibration) episodes play seeds BASE + i",
    )
    p.add_argument("--test-seed-base", type=int, default=TEST_SEED_BASE, help="reported episodes play seeds BASE + i")
    p.add_argument(
        "--warning-reading",
        default="path_h4",
        help="the reading calibrated as 'warning' (and used by the shield comparison): path (the paper's "
        "m*-step path), path_h<k> (k steps, action held) or pi_path_h<k> (k steps, the agent's "
        "policy after the first action)",
    )
    p.add_argument(
        "--checkpoint-reading",
        choices=("warning", "paper"),
        default="warning",
        help="which calibrated reading --write-checkpoint puts in the checkpoint for the overlay and shield",
    )
    p.add_argument("--no-policy-paths", action="store_true", help="skip the policy rollouts (pi_path_*; faster)")
    p.add_argument(
        "--out", type=Path, default=None, help="output directory (default runs/risk-quality/<scenario>-<time>)"
    )


def parse_reading(name: str) -> tuple[int | None, str]:
    """A reading's name -> (warning_steps, warning_rollout): "path" = (None, "hold") is the paper's m*-step
    path; "path_h{k}" = (k, "hold"); "pi_path_h{k}" = (k, "policy"). Other readings cannot drive the overlay."""
    if name == "path":
        return None, "hold"
    for prefix, rollout in (("pi_path_h", "policy"), ("path_h", "hold")):
        if name.startswith(prefix) and name[len(prefix) :].isdigit() and int(name[len(prefix) :]) >= 1:
            return int(name[len(prefix) :]), rollout
    raise UserError(
        f"--warning-reading {name!r}: choose path, path_h<k> or pi_path_h<k> (k steps, k <= {LOGGED_STEPS})"
    )


def use_reading(agent, name: str, calibration) -> None:
    """Make the agent's overlay/shield risk the reading `name` through `calibration` (training is untouched)."""
    steps, rollout = parse_reading(name)
    agent.world_model.config.warning_steps = steps
    agent.config.world_model = {**agent.config.world_model, "warning_steps": steps}
    agent.config.warning_rollout = rollout
    agent.risk_calibration = calibration


def apply_shield_settings(agent, args: argparse.Namespace) -> None:
    """The shield's settings from the command line. It scores the calibrated risk, so its threshold is on that
    scale: the calibrated alarm threshold (the shield acts when the overlay alarms) unless --shield-threshold
    chose another; candidate noise and perturbed dimensions stay the checkpoint's unless given."""
    agent.config.shield_threshold = (
        agent.risk_calibration.threshold if args.shield_threshold is None else args.shield_threshold
    )
    if args.shield_noise is not None:
        agent.config.shield_noise = args.shield_noise
    if args.shield_perturb is not None:
        agent.config.shield_perturb = args.shield_perturb


def run(args: argparse.Namespace) -> int:
    import json

    import torch

    from gtr2l.agents import load_agent
    from gtr2l.models.calibration import RiskCalibration
    from gtr2l.scenarios import get_spec, make_env
    from gtr2l.training.train import parse_overrides

    torch.set_num_threads(1)
    agent = load_agent(args.checkpoint, get_spec(args.scenario) if args.scenario else None)
    if getattr(agent, "world_model", None) is None or not hasattr(agent, "calibrated"):
        raise UserError(f"{args.checkpoint}: not a GTR2L checkpoint; risk-quality scores a GTR2L world model")
    spec = get_spec(args.scenario or agent.scenario)
    parse_reading(args.warning_reading)
    for k, v in parse_overrides(args.set).items():
        if not hasattr(agent.world_model.config, k):
            raise UserError(f"--set {k}: not a world-model config field")
        setattr(agent.world_model.config, k, v)
        agent.config.world_model = {**agent.config.world_model, k: v}  # and into a written checkpoint
    out = args.out or Path("runs") / "risk-quality" / f"{spec.name}-{time.strftime('%Y%m%d-%H%M%S')}"
    out.mkdir(parents=True, exist_ok=True)
    if not args.drivers and args.from_logs is None:
        return run_shield_only(args, agent, spec, out)
    env = make_env(spec.name, flow=args.flow)
    scorer = Scorer(agent, policy_paths=not args.no_policy_paths)
    val_seeds = [args.val_seed_base + i for i in range(args.val_episodes)]
    test_seeds = [args.test_seed_base + i for i in range(args.episodes)]
    val: list[M.EpisodeLog] = []
    test: dict[str, list[M.EpisodeLog]] = {}
    if args.from_logs is not None:  # report again from runs' steps.npz, without driving
        for path in args.from_logs:
            saved = load_logs(path)
            val += saved["val"]
            for lg in [*saved["val"], *saved["test"]]:
                derive_readings(lg.scores)
            for lg in saved["test"]:
                test.setdefault(lg.driver, []).append(lg)
    try:
        for name in args.drivers if args.from_logs is None else ():
            driver = make_driver(name, env, agent)
            if driver is None:
                print(f"note: driver {name!r} is not available in this build; skipped")
                continue
            val += run_episodes(env, name, driver, scorer, val_seeds, f"{name} validation")
            test[name] = run_episodes(env, name, driver, scorer, test_seeds, f"{name} test")
        if args.from_logs is None:  # first, so nothing driven is lost if the report fails
            save_logs(out / "steps.npz", val, [x for L in test.values() for x in L])
        if not val or not any(test.values()):
            print(
                f"wrote {out}/steps.npz; no report without both validation and test episodes (pool runs with "
                "--from-logs A/steps.npz B/steps.npz)"
            )
            return 0
        if args.warning_reading not in val[0].scores:
            raise UserError(
                f"--warning-reading {args.warning_reading!r}: not in these logs (logged up to "
                f"{LOGGED_STEPS} steps; pi_path_* needs the policy paths)"
            )
        # calibrations and thresholds: validation episodes only
        fitted_on = (
            f"{spec.name}: {len(val)} validation episodes ({', '.join(sorted({lg.driver for lg in val}))}), "
            f"seeds {args.val_seed_base}+i"
        )
        calibs = {}
        for shown, raw_name in (("calibrated", "path"), ("warning", args.warning_reading)):
            raw, label = M.pooled(val, raw_name, CALIBRATION_HORIZON)
            calibs[shown] = RiskCalibration.fit(
                raw,
                label,
                horizon_s=CALIBRATION_HORIZON,
                reading=raw_name,
                target_false_alarms_per_min=args.target_fa,
                fitted_on=fitted_on,
            )
            for lg in [*val, *(x for L in test.values() for x in L)]:
                lg.scores[shown] = calibs[shown](lg.scores[raw_name])
        scores = tuple(n for n in REPORT_SCORES if n in val[0].scores)  # logs of an older run may lack a score
        thresholds = {name: M.threshold_for_false_alarms(val, name, args.target_fa) for name in scores}
        for shown, calib in calibs.items():
            calib.threshold, calib.ttc_threshold = thresholds[shown], thresholds["inv_ttc"]
        rows, val_rows = [], []
        groups = {**{n: L for n, L in test.items()}, "all": [x for L in test.values() for x in L]}
        val_groups = {d: [lg for lg in val if lg.driver == d] for d in test}
        val_groups["all"] = val
        for name, logs in groups.items():
            for r in evaluate_scores(logs, thresholds, scores, args.bootstrap):
                r.driver = name
                rows.append(r)
        for name, logs in val_groups.items():  # in-sample (thresholds fitted here): for choosing a reading only
            for r in evaluate_scores(logs, thresholds, scores, 0):
                r.driver = name
                val_rows.append(r)
        all_test = groups["all"]
        reliability_png(
            all_test,
            ("path", "calibrated", args.warning_reading, "warning"),
            out / "reliability.png",
            f"{spec.name}, test seeds, all drivers: collision within {CALIBRATION_HORIZON:g} s",
        )
        diag = diagnostics(all_test)
        shield = None
        if args.shield_episodes:
            use_reading(agent, args.warning_reading, calibs["warning"])
            apply_shield_settings(agent, args)
            shield = shield_comparison(
                env, agent, [args.test_seed_base + args.shield_first_seed + i for i in range(args.shield_episodes)]
            )
    finally:
        env.close()
    table, val_table = markdown(rows), markdown(val_rows)
    tradeoff = tradeoff_markdown(
        val, groups, tuple(n for n in ("path", "f_m", "warning", "inv_ttc", "inv_gap") if n in scores)
    )
    (out / "tradeoff.md").write_text(
        "thresholds set on the validation episodes for each budget; reported on the test episodes\n\n" + tradeoff + "\n"
    )
    print(table)
    print("\n" + json.dumps(diag, indent=1))
    if shield:
        print("\nshield:", json.dumps(shield))
    (out / "table.md").write_text(table + "\n")
    (out / "val_table.md").write_text(
        "validation episodes, thresholds fitted on them (in-sample): for choosing a "
        "reading, not for reporting\n\n" + val_table + "\n"
    )
    (out / "summary.json").write_text(
        json.dumps(
            {
                "checkpoint": str(args.checkpoint),
                "scenario": spec.name,
                "flow": env.flow,
                "drivers": list(test),
                "val_episodes": len(val),
                "test_episodes": sum(map(len, test.values())),
                "target_fa_per_min": args.target_fa,
                "validation_seeds": f"{args.val_seed_base}+i",
                "test_seeds": f"{args.test_seed_base}+i",
                "warning_reading": args.warning_reading,
                "world_model_overrides": args.set,
                "thresholds": thresholds,
                "diagnostics": diag,
                "shield": shield,
                "calibration": {
                    k: {"reading": c.reading, "xs": c.xs.tolist(), "ys": c.ys.tolist(), "threshold": c.threshold}
                    for k, c in calibs.items()
                },
            },
            indent=1,
        )
    )
    if args.write_checkpoint is not None:
        reading = "path" if args.checkpoint_reading == "paper" else args.warning_reading
        use_reading(agent, reading, calibs["calibrated" if args.checkpoint_reading == "paper" else "warning"])
        apply_shield_settings(agent, args)
        agent.save(args.write_checkpoint)
        print(
            f"wrote {args.write_checkpoint} (overlay reading {reading}, alarm threshold "
            f"{agent.risk_calibration.threshold:.3f}, shield threshold {agent.config.shield_threshold:.3f}, "
            f"shield noise {agent.config.shield_noise:g})"
        )
    print(f"wrote {out}/table.md, val_table.md, tradeoff.md, summary.json, reliability.png")
    return 0


def run_shield_only(args, agent, spec, out: Path) -> int:
    """Shield off vs on over the test seeds, the shield scoring the checkpoint's calibrated (warning) risk."""
    import json

    from gtr2l.scenarios import make_env

    if not args.shield_episodes:
        raise UserError("nothing to do: give --drivers, or --shield-episodes N for the shield comparison alone")
    if agent.risk_calibration is None:
        raise UserError(
            f"{args.checkpoint} carries no risk calibration; write one first with "
            "`main.py risk-quality --checkpoint ... --write-checkpoint FILE`"
        )
    apply_shield_settings(agent, args)
    env = make_env(spec.name, flow=args.flow)
    try:
        first = args.test_seed_base + args.shield_first_seed
        result = shield_comparison(env, agent, [first + i for i in range(args.shield_episodes)])
    finally:
        env.close()
    result.update(
        checkpoint=str(args.checkpoint),
        scenario=spec.name,
        shield_threshold=agent.config.shield_threshold,
        shield_noise=agent.config.shield_noise,
        shield_perturb=agent.config.shield_perturb,
        shield_risk=agent.config.shield_risk,
        reading=agent.risk_calibration.reading,
        warning_steps=agent.world_model.config.warning_steps,
        warning_rollout=agent.config.warning_rollout,
        test_seeds=f"{first}+i",
    )
    print(json.dumps(result, indent=1))
    (out / "shield.json").write_text(json.dumps(result, indent=1))
    print(f"wrote {out}/shield.json")
    return 0


def save_logs(path: Path, val: list[M.EpisodeLog], test: list[M.EpisodeLog]) -> None:
    """Every logged step (both splits) in one .npz, so a report can be redone without driving again."""
    arrays: dict[str, np.ndarray] = {}
    for split, logs in (("val", val), ("test", test)):
        for i, lg in enumerate(logs):
            key = f"{split}/{i}"
            arrays[f"{key}/meta"] = np.array(
                [lg.seed, np.nan if lg.collision_time is None else lg.collision_time, lg.duration]
            )
            arrays[f"{key}/driver"] = np.array(lg.driver)
            arrays[f"{key}/times"] = lg.times
            for name, v in lg.scores.items():
                arrays[f"{key}/score/{name}"] = v
    np.savez_compressed(path, **arrays)  # type: ignore[arg-type]  # numpy's stub types **kwds as allow_pickle too


def load_logs(path: Path) -> dict[str, list[M.EpisodeLog]]:
    """The logs `save_logs` wrote: {"val": [...], "test": [...]}."""
    data = np.load(path)
    out: dict[str, dict[int, M.EpisodeLog]] = {"val": {}, "test": {}}
    for key in data.files:
        split, i, *rest = key.split("/")
        lg = out[split].setdefault(int(i), M.EpisodeLog(0, "", np.zeros(0)))
        if rest == ["meta"]:
            seed, ct, dur = data[key]
            lg.seed, lg.collision_time, lg.duration = int(seed), None if np.isnan(ct) else float(ct), float(dur)
        elif rest == ["driver"]:
            lg.driver = str(data[key])
        elif rest == ["times"]:
            lg.times = data[key]
        else:
            lg.scores[rest[1]] = data[key]
    return {k: [v[i] for i in sorted(v)] for k, v in out.items()}


def diagnostics(logs: list[M.EpisodeLog]) -> dict[str, float]:
    """Where σ̂ and κ stand (issue 14's review of Eq. 8-10), over all logged steps."""
    cat = {
        k: np.concatenate([lg.scores[k] for lg in logs])
        for k in ("kappa", "sigma_hat", "aleatoric", "epistemic", "nearest_m")
    }
    near = cat["nearest_m"] < 20.0
    total = cat["aleatoric"] + cat["epistemic"]
    return {
        "steps": int(len(cat["kappa"])),
        "share_near_20m": float(near.mean()),
        "kappa_zero_share_when_near": float(np.mean(cat["kappa"][near] == 0)) if near.any() else float("nan"),
        "sigma_hat_mean": float(cat["sigma_hat"].mean()),
        "aleatoric_share": float(np.mean(cat["aleatoric"] / np.maximum(total, 1e-12))),
    }
