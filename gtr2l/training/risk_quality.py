"""`main.py risk-quality`: is the world model's risk a warning a driver could use? (issue 14)

Runs episodes of one scenario with several drivers, scores every decision step with the checkpoint's world
model and with a kinematic baseline, and reports, for "collision within 1 / 2 / 3 s": AUROC and average
precision with bootstrap intervals over episodes, a reliability diagram, the lead of the alarm before each
collision, the share of collisions warned >= 1 s ahead and false alarms per minute of collision-free driving.

Scores logged at each decision step, all for the action the driver is about to apply:
  path        raw 1 − Π(1 − ĉ_t) over the m*-step path with the action held (WorldModel.lookahead): what the
              app's overlay shows, before calibration
  calibrated  the same through the checkpoint's (or this run's) isotonic calibration
  f_m         f(s^m, a^m) at the end of that path (Eq. 12)
  f_one_step  f(s, a) as the app showed it before issue 14 (one step, top level only)
  path_fixed  the path probability over m_max steps whatever σ̂ (warning_steps = m_max; "path" follows the
              checkpoint's warning_steps, None = m* of Eq. 11)
  path_top    the path probability with the top level's members only (risk_levels="top")
  path_l0     the path probability from level 0 alone (is level 1 adding anything?)
  inv_ttc     the baseline: 1 / time-to-collision from the Frame (constant velocities, boxes in the ego frame)

Seeds: validation episodes use VALIDATION_SEED_BASE + i and test episodes TEST_SEED_BASE + i, disjoint from
training (run_seed·100 000 + i, below 10^7) and from `main.py evaluate` (10^7 + 1000·r + i). Calibration and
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
from gtr2l.models.ttc import inverse_ttc
from gtr2l.training import risk_metrics as M

VALIDATION_SEED_BASE = 20_000_000
TEST_SEED_BASE = 30_000_000
HORIZONS = (1.0, 2.0, 3.0)
CALIBRATION_HORIZON = 2.0  # the calibrated probability is of a collision within this many seconds
SCORES = ("path", "calibrated", "path_fixed", "f_m", "f_one_step", "path_top", "path_l0", "inv_ttc")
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
class Scorer:
    """Every score of SCORES for one (obs, action, frame), from the agent's world model."""

    def __init__(self, agent):
        self.agent, self.model = agent, agent.world_model

    def __call__(self, obs: np.ndarray, action: np.ndarray, frame: Frame) -> dict[str, float]:
        import torch

        wm, cfg = self.model, self.model.config
        o, a = obs[None].astype(np.float32), np.clip(action, -1, 1)[None].astype(np.float32)
        la = wm.lookahead(o, a)
        out = {"path": float(la.path_probability()[0]), "f_m": float(la.final_risk()[0])}
        out["calibrated"] = float(self.agent.calibrated(np.array([out["path"]]))[0])
        saved, saved_steps = cfg.risk_levels, cfg.warning_steps
        try:
            cfg.warning_steps = cfg.m_max
            out["path_fixed"] = float(wm.lookahead(o, a).path_probability()[0])
            cfg.warning_steps = saved_steps
            cfg.risk_levels = "top"
            out["path_top"] = float(wm.lookahead(o, a).path_probability()[0])
            with torch.inference_mode():
                out["f_one_step"] = float(wm.predict(o, a).risk[0])
                p0 = wm.predict(o, a)
                out["kappa"], out["sigma_hat"] = float(p0.kappa[0]), float(p0.sigma_hat[0])
                out["aleatoric"], out["epistemic"] = float(p0.aleatoric_var[0]), float(p0.epistemic_var[0])
        finally:
            cfg.risk_levels, cfg.warning_steps = saved, saved_steps
        out["path_l0"] = float(wm.lookahead(o, a, level=0).path_probability()[0])
        out["lead_steps"] = float(la.m_star[0])
        out["inv_ttc"] = inverse_ttc(frame)
        out["nearest_m"] = min((math.hypot(u.x - frame.ego.x, u.y - frame.ego.y) for u in frame.actors), default=math.inf)
        return out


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
        scores = {k: np.array([r[k] for r in rows]) for k in rows[0]}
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


def evaluate_scores(logs: list[M.EpisodeLog], thresholds: dict[str, float], scores: tuple[str, ...],
                    n_boot: int) -> list[Row]:
    rows = []
    for name in scores:
        stats_auc, stats_ap = {}, {}
        for h in HORIZONS:
            stats_auc[h] = M.bootstrap(logs, lambda L, h=h: M.auroc(*M.pooled(L, name, h)), n_boot)
            stats_ap[h] = M.bootstrap(logs, lambda L, h=h: M.average_precision(*M.pooled(L, name, h)), n_boot)
        thr = thresholds[name]
        leads = M.lead_times(logs, name, thr)
        rows.append(Row(logs[0].driver if logs else "", name, len(logs), len(leads), stats_auc, stats_ap, thr,
                        float(np.median(leads)) if len(leads) else float("nan"),
                        float(np.mean(leads >= 1.0)) if len(leads) else float("nan"),
                        M.false_alarms_per_minute(logs, name, thr)))
    return rows


def _ci(v: tuple[float, float, float]) -> str:
    return "n/a" if not np.isfinite(v[0]) else f"{v[0]:.2f} [{v[1]:.2f}, {v[2]:.2f}]"


def markdown(rows: list[Row]) -> str:
    head = ("| driver | score | episodes | collisions | AUROC 1 s | AUROC 2 s | AUROC 3 s | AP 1 s | AP 2 s | AP 3 s "
            "| alarm threshold | median lead (s) | warned >= 1 s | false alarms / min |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for r in rows:
        lines.append(f"| {r.driver} | {r.score} | {r.episodes} | {r.collisions} | "
                     + " | ".join(_ci(r.auroc[h]) for h in HORIZONS) + " | "
                     + " | ".join(_ci(r.ap[h]) for h in HORIZONS)
                     + f" | {r.threshold:.3g} | {r.median_lead:.2f} | {r.warned_1s:.0%} | {r.fa_per_min:.2f} |")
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
    rng = np.random.default_rng(0)
    diffs = [float(np.mean(c_on[i] - c_off[i])) for i in (rng.integers(len(seeds), size=len(seeds)) for _ in range(n_boot))]
    lo, hi = np.quantile(diffs, [0.025, 0.975])
    return {"episodes": len(seeds), "cr_off": float(c_off.mean()), "cr_on": float(c_on.mean()),
            "sr_off": float(s_off.mean()), "sr_on": float(s_on.mean()), "cr_diff": float((c_on - c_off).mean()),
            "cr_diff_ci": (float(lo), float(hi)), "only_off_collides": int(np.sum((c_off == 1) & (c_on == 0))),
            "only_on_collides": int(np.sum((c_off == 0) & (c_on == 1))), "shield_share": used[0] / max(used[1], 1)}


# --- command line ---------------------------------------------------------------------------------------------
def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--checkpoint", required=True, help="a GTR2L checkpoint (its world model is scored)")
    p.add_argument("--scenario", default=None, help="scenario (default: the checkpoint's)")
    p.add_argument("--flow", default=None)
    p.add_argument("--drivers", nargs="*", default=list(DRIVERS),
                   help=f"from {', '.join(DRIVERS)}, agent_shield; none (with --shield-episodes): only the shield "
                        "comparison, with the checkpoint's own calibration")
    p.add_argument("--val-episodes", type=int, default=20, help="validation episodes per driver (calibration, thresholds)")
    p.add_argument("--episodes", type=int, default=40, help="test episodes per driver (what is reported)")
    p.add_argument("--target-fa", type=float, default=0.2, help="false alarms per minute the thresholds are set for")
    p.add_argument("--bootstrap", type=int, default=300, help="bootstrap resamples for the intervals")
    p.add_argument("--write-checkpoint", type=Path, default=None,
                   help="write the checkpoint with this run's calibration and alarm threshold to this file")
    p.add_argument("--shield-episodes", type=int, default=0, help="also compare CR with the shield off / on on this many test seeds")
    p.add_argument("--shield-threshold", type=float, default=None, help="shield threshold (default: the calibrated alarm threshold)")
    p.add_argument("--shield-first-seed", type=int, default=0, help="the shield comparison plays test seeds "
                   "TEST_SEED_BASE + this + i (a fresh block to confirm a setting chosen on other seeds)")
    p.add_argument("--shield-noise", type=float, default=None, help="std of the shield's candidate perturbation "
                   "(default: the checkpoint's shield_noise)")
    p.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE",
                   help="world-model config overrides for this run, e.g. risk_levels=top kappa_floor=0.5")
    p.add_argument("--from-logs", type=Path, default=None, metavar="STEPS_NPZ",
                   help="report (and calibrate) from the steps.npz of an earlier run instead of driving")
    p.add_argument("--out", type=Path, default=None, help="output directory (default runs/risk-quality/<scenario>-<time>)")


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
    scorer = Scorer(agent)
    val: list[M.EpisodeLog] = []
    test: dict[str, list[M.EpisodeLog]] = {}
    if args.from_logs is not None:  # report again from a run's steps.npz, without driving
        saved = load_logs(args.from_logs)
        val = saved["val"]
        for lg in saved["test"]:
            test.setdefault(lg.driver, []).append(lg)
    try:
        for name in args.drivers if args.from_logs is None else ():
            driver = make_driver(name, env, agent)
            if driver is None:
                print(f"note: driver {name!r} is not available in this build; skipped")
                continue
            val += run_episodes(env, name, driver, scorer,
                                [VALIDATION_SEED_BASE + i for i in range(args.val_episodes)], f"{name} validation")
            test[name] = run_episodes(env, name, driver, scorer,
                                      [TEST_SEED_BASE + i for i in range(args.episodes)], f"{name} test")
        if args.from_logs is None:  # first, so nothing driven is lost if the report fails
            save_logs(out / "steps.npz", val, [x for L in test.values() for x in L])
        # calibration and thresholds: validation episodes only
        raw, label = M.pooled(val, "path", CALIBRATION_HORIZON)
        calib = RiskCalibration.fit(raw, label, horizon_s=CALIBRATION_HORIZON, target_false_alarms_per_min=args.target_fa,
                                    fitted_on=f"{spec.name}: {len(val)} validation episodes "
                                              f"({', '.join(test)}), seeds {VALIDATION_SEED_BASE}+i")
        for lg in [*val, *(x for L in test.values() for x in L)]:
            lg.scores["calibrated"] = calib(lg.scores["path"])
        scores = tuple(n for n in SCORES if n in val[0].scores)  # logs of an older run may lack a score
        thresholds = {name: M.threshold_for_false_alarms(val, name, args.target_fa) for name in scores}
        calib.threshold, calib.ttc_threshold = thresholds["calibrated"], thresholds["inv_ttc"]
        rows = []
        for name, logs in test.items():
            rows += evaluate_scores(logs, thresholds, scores, args.bootstrap)
        all_test = [x for L in test.values() for x in L]
        for r in evaluate_scores(all_test, thresholds, scores, args.bootstrap):
            r.driver = "all"
            rows.append(r)
        reliability_png(all_test, ("path", "calibrated"), out / "reliability.png",
                        f"{spec.name}, test seeds, all drivers: collision within {CALIBRATION_HORIZON:g} s")
        diag = diagnostics(all_test)
        shield = None
        if args.shield_episodes:
            agent.risk_calibration = calib
            agent.config.shield_threshold = calib.threshold if args.shield_threshold is None else args.shield_threshold
            shield = shield_comparison(env, agent, [TEST_SEED_BASE + i for i in range(args.shield_episodes)])
            agent.risk_calibration = None
    finally:
        env.close()
    table = markdown(rows)
    print(table)
    print("\n" + json.dumps(diag, indent=1))
    if shield:
        print("\nshield:", json.dumps(shield))
    (out / "table.md").write_text(table + "\n")
    (out / "summary.json").write_text(json.dumps({
        "checkpoint": str(args.checkpoint), "scenario": spec.name, "flow": env.flow, "drivers": list(test),
        "val_episodes": len(val), "test_episodes": sum(map(len, test.values())), "target_fa_per_min": args.target_fa,
        "validation_seeds": f"{VALIDATION_SEED_BASE}+i", "test_seeds": f"{TEST_SEED_BASE}+i",
        "world_model_overrides": args.set, "thresholds": thresholds, "diagnostics": diag, "shield": shield,
        "calibration": {"xs": calib.xs.tolist(), "ys": calib.ys.tolist(), "threshold": calib.threshold},
    }, indent=1))
    if args.write_checkpoint is not None:
        agent.risk_calibration = calib
        agent.save(args.write_checkpoint)
        print(f"wrote {args.write_checkpoint} (calibration threshold {calib.threshold:.3f})")
    print(f"wrote {out}/table.md, summary.json, reliability.png")
    return 0


def run_shield_only(args, agent, spec, out: Path) -> int:
    """Shield off vs on over the test seeds, the shield scoring the checkpoint's calibrated path risk."""
    import json

    from gtr2l.scenarios import make_env

    if not args.shield_episodes:
        raise UserError("nothing to do: give --drivers, or --shield-episodes N for the shield comparison alone")
    if agent.risk_calibration is None:
        raise UserError(f"{args.checkpoint} carries no risk calibration; write one first with "
                        "`main.py risk-quality --checkpoint ... --write-checkpoint FILE`")
    agent.config.shield_threshold = (agent.risk_calibration.threshold if args.shield_threshold is None
                                     else args.shield_threshold)
    if args.shield_noise is not None:
        agent.config.shield_noise = args.shield_noise
    env = make_env(spec.name, flow=args.flow)
    try:
        first = TEST_SEED_BASE + args.shield_first_seed
        result = shield_comparison(env, agent, [first + i for i in range(args.shield_episodes)])
    finally:
        env.close()
    result.update(checkpoint=str(args.checkpoint), scenario=spec.name, shield_threshold=agent.config.shield_threshold,
                  shield_noise=agent.config.shield_noise,
                  shield_risk=agent.config.shield_risk, test_seeds=f"{first}+i")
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
            arrays[f"{key}/meta"] = np.array([lg.seed, np.nan if lg.collision_time is None else lg.collision_time, lg.duration])
            arrays[f"{key}/driver"] = np.array(lg.driver)
            arrays[f"{key}/times"] = lg.times
            for name, v in lg.scores.items():
                arrays[f"{key}/score/{name}"] = v
    np.savez_compressed(path, **arrays)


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
    cat = {k: np.concatenate([lg.scores[k] for lg in logs]) for k in ("kappa", "sigma_hat", "aleatoric", "epistemic", "nearest_m")}
    near = cat["nearest_m"] < 20.0
    total = cat["aleatoric"] + cat["epistemic"]
    return {"steps": int(len(cat["kappa"])), "share_near_20m": float(near.mean()),
            "kappa_zero_share_when_near": float(np.mean(cat["kappa"][near] == 0)) if near.any() else float("nan"),
            "sigma_hat_mean": float(cat["sigma_hat"].mean()),
            "aleatoric_share": float(np.mean(cat["aleatoric"] / np.maximum(total, 1e-12)))}
