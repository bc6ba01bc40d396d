"""Ship a trained agent as package data: ``gtr2l/pretrained/<scenario>.pt`` plus ``<scenario>.json``.

    python main.py pretrained RUN_DIR [--episodes 20] [--compare idm sac:RUN_DIR2]
    python main.py pretrained --calibrated FILE.pt [--calibration-command "..."]
    python -m gtr2l.training.pretrained RUN_DIR ...        the same, without main.py

The .pt is the run's final policy, world model and barrier without buffers or optimiser states (a few MB,
loadable with `gtr2l.agents.load_agent`). The .json records the training command and budget (episodes,
environment steps, wall time) and the evaluation metrics on fresh seeds (`gtr2l.training.evaluate`), next to
the methods named in --compare evaluated on the very same episode seeds.

`--calibrated` ships the risk calibration `main.py risk-quality --write-checkpoint` fitted for a shipped agent
(the overlay's reading, alarm and shield thresholds): it checks that FILE holds the very networks already
shipped, replaces the .pt, re-evaluates the agent's two rows on the json's own seeds (the shield now scores the
calibrated risk) and records the calibration in the json; the comparison rows do not depend on it and stay.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

import torch

from gtr2l.agents import load_agent, read_checkpoint
from gtr2l.errors import UserError
from gtr2l.scenarios import get_spec, make_env
from gtr2l.scenarios.spec import ScenarioSpec
from gtr2l.training.evaluate import episode_seeds, evaluate_policy, make_policy
from gtr2l.training.metrics import summarize
from gtr2l.training.train import FINAL_NAME, read_progress

PRETRAINED_DIR = Path(__file__).resolve().parents[1] / "pretrained"
# What a shipped agent must reach on held-out seeds (issue 15), by the scenario's paper index: (minimum SR,
# maximum CR or None). The app calls an agent that misses it unfinished.
SHIPPING_TARGETS: dict[int, tuple[float, float | None]] = {
    1: (0.95, 0.03),
    2: (0.95, 0.03),
    3: (0.95, 0.03),
    4: (0.9, None),
    5: (0.9, None),
    6: (0.9, None),
}


def pretrained_path(scenario: str) -> Path:
    return PRETRAINED_DIR / f"{scenario}.pt"


def target_shortfall(spec: ScenarioSpec, metrics: dict) -> str:
    """How the agent's held-out metrics ({"SR": .., "CR": ..}) miss `spec`'s shipping target; "" if they meet it."""
    min_sr, max_cr = SHIPPING_TARGETS[spec.paper_index]
    misses = [f"SR {metrics['SR']:.2f} < {min_sr}"] if metrics["SR"] < min_sr else []
    if max_cr is not None and metrics["CR"] > max_cr:
        misses.append(f"CR {metrics['CR']:.2f} > {max_cr}")
    return ", ".join(misses)


def agent_metrics(info: dict) -> dict:
    """The agent's own held-out metrics in a shipped agent's .json: its first row (with its shield)."""
    return next(iter(info["evaluation"]["metrics"].values()))["mean"]


def evaluated_version(info: dict, trained_on: int) -> int:
    """The scenario version a shipped agent's evaluation rows were measured on: recorded in its json since
    `--reevaluate` existed; before that, `trained_on`, the version the agent was trained (and then evaluated) on."""
    recorded = info.get("evaluation", {}).get("scenario_version")
    return int(recorded) if recorded else int(trained_on)


def shipped_evaluation_version(checkpoint: Path, trained_on: int) -> int | None:
    """`evaluated_version` of the json beside a shipped checkpoint trained on version `trained_on` (None
    without a json)."""
    try:
        return evaluated_version(json.loads(Path(checkpoint).with_suffix(".json").read_text()), trained_on)
    except (OSError, ValueError, KeyError, TypeError):
        return None


def shipped_evaluation(checkpoint: Path) -> dict | None:
    """`agent_metrics` of the .json beside a shipped checkpoint, or None when there is no such record (e.g. a
    run's own checkpoint)."""
    try:
        return agent_metrics(json.loads(Path(checkpoint).with_suffix(".json").read_text()))
    except (OSError, ValueError, KeyError, StopIteration, TypeError):
        return None


def training_budget(run_dir: Path) -> dict:
    cfg = json.loads((run_dir / "config.json").read_text())
    rows = read_progress(run_dir / "progress.csv")
    last = rows[-1] if rows else {}
    train_command = (
        f"python main.py train --method {cfg['method']} --scenario {cfg['scenario']} --flow {cfg['flow']} "
        f"--episodes {cfg['episodes']} --seed {cfg['seed']}"
        + "".join(f" --set {k}={json.dumps(v)}" for k, v in cfg["overrides"].items())
    )
    if "experiment" in cfg:  # a grid run: the grid command and the run's folder, which `--only` selects
        train_command = f"python {cfg['command']} --only '{Path(*run_dir.parts[-3:]).as_posix()}'"
    return {
        "command": train_command,
        "method": cfg["method"],
        "scenario": cfg["scenario"],
        "flow": cfg["flow"],
        "seed": cfg["seed"],
        "episodes": int(float(last.get("episode", 0))),
        "env_steps": int(float(last.get("steps", 0))),
        "wall_s": float(last.get("wall_s", 0.0)),
        "training_collisions_TNC": int(float(last.get("TNC", 0))),
        "torch_threads": cfg.get("torch_threads"),
    }


def evaluate_methods(spec, flow, entries: list[tuple[str, str | None]], episodes: int) -> dict:
    """Metrics of each (label/method, checkpoint) on the same evaluation seeds (run seed 0)."""
    seeds = episode_seeds(0, episodes)
    env = make_env(spec.name, flow=flow)
    out = {}
    try:
        for label, ckpt in entries:
            method = label.split(" ")[0]
            shield = "no shield" not in label
            policy = make_policy(method, env, ckpt, shield=shield)
            records = evaluate_policy(env, policy, seeds, desc=label)
            s = summarize(label, spec.name, {0: records}, spec.v_max)
            out[label] = {"mean": s.mean, "std_over_windows": s.std, "episodes": s.episodes}
    finally:
        env.close()
    return out


def export(run_dir: Path, episodes: int, compare: list[str], note: str = "") -> Path:
    run_dir = Path(run_dir)
    final = run_dir / FINAL_NAME
    if not final.is_file():
        raise UserError(
            f"{run_dir} is not a finished training run (no {FINAL_NAME} in it); pass the folder "
            "`main.py train` wrote, runs/<method>-<scenario>/seed-<n>-<time>/"
        )
    state = read_checkpoint(final)
    spec = get_spec(state["scenario"])
    agent = load_agent(final, spec)
    out = pretrained_path(spec.name)
    out.parent.mkdir(parents=True, exist_ok=True)
    agent.save(out)  # policy + critics + world model + barrier, no buffers / optimisers
    budget = training_budget(run_dir)
    entries: list[tuple[str, str | None]] = [(f"{budget['method']} (shield)", str(out))]
    if budget["method"] == "gtr2l":
        entries.append(("gtr2l (no shield)", str(out)))
    for item in compare:
        if ":" in item:
            method, other = item.split(":", 1)
            entries.append((f"{method} (same budget)", str(Path(other) / FINAL_NAME)))
        else:
            entries.append((item, None))
    metrics = evaluate_methods(spec, budget["flow"], entries, episodes)
    info = {
        "checkpoint": out.name,
        "size_bytes": out.stat().st_size,
        "training": budget,
        "evaluation": {
            "episodes": episodes,
            "episode_seeds": f"evaluate.episode_seeds(0, {episodes})",
            "scenario_version": spec.version,
            "metrics": metrics,
        },
        "note": note,
    }
    out.with_suffix(".json").write_text(json.dumps(info, indent=2) + "\n")
    return out


def _same_networks(a: dict, b: dict) -> bool:
    """Whether two checkpoints' module weights are identical (tensor by tensor)."""
    ma, mb = a["modules"], b["modules"]
    if ma.keys() != mb.keys():
        return False
    for name in ma:
        if ma[name].keys() != mb[name].keys():
            return False
        if not all(torch.equal(ma[name][k], mb[name][k]) for k in ma[name]):
            return False
    return True


def install_calibrated(checkpoint: Path, command: str = "") -> Path:
    """Ship `checkpoint` (a shipped agent with a risk calibration written in) in place of the shipped .pt."""
    state = read_checkpoint(checkpoint)
    calib = state.get("extra", {}).get("risk_calibration")
    if calib is None:
        raise UserError(
            f"{checkpoint} carries no risk calibration; write one with `main.py risk-quality --checkpoint "
            "gtr2l/pretrained/<scenario>.pt ... --write-checkpoint FILE` first"
        )
    spec = get_spec(state["scenario"])
    out = pretrained_path(spec.name)
    js = out.with_suffix(".json")
    if not out.is_file() or not js.is_file():
        raise UserError(f"no shipped agent for {spec.name} ({out}); ship one with `main.py pretrained RUN_DIR`")
    shipped = read_checkpoint(out)
    if not _same_networks(state, shipped):
        raise UserError(
            f"{checkpoint} does not hold the networks of the shipped {out.name}: calibrate the shipped agent "
            f"(`main.py risk-quality --checkpoint {out} ... --write-checkpoint FILE`)"
        )
    info = json.loads(js.read_text())
    agent = load_agent(checkpoint, spec)
    evaluated_on = evaluated_version(info, shipped.get("scenario_version") or 1)
    agent.save(out)
    if evaluated_on == spec.version:
        episodes = int(info["evaluation"]["episodes"])
        entries: list[tuple[str, str | None]] = [("gtr2l (shield)", str(out)), ("gtr2l (no shield)", str(out))]
        info["evaluation"]["metrics"].update(evaluate_methods(spec, info["training"]["flow"], entries, episodes))
        rows = "the agent's rows were re-evaluated with this calibration (the shield scores the calibrated risk)"
    else:  # its rows and the comparison rows were measured on an earlier version: re-running only its own would
        # compare across versions
        rows = (
            f"the rows were measured before this calibration, on scenario version {evaluated_on} (now "
            f"{spec.version}); they were not re-evaluated, so the shield row is the shield before calibration"
        )
    cfg = state["config"]
    info["risk_calibration"] = {
        "reading": calib["reading"],
        "horizon_s": calib["horizon_s"],
        "alarm_threshold": calib["threshold"],
        "target_false_alarms_per_min": calib["target_false_alarms_per_min"],
        "ttc_threshold": calib["ttc_threshold"],
        "fitted_on": calib["fitted_on"],
        "shield_threshold": cfg.get("shield_threshold"),
        "shield_noise": cfg.get("shield_noise"),
        "command": command,
        "rows_reevaluated": evaluated_on == spec.version,
        "rows": rows,
    }
    info["size_bytes"] = out.stat().st_size
    js.write_text(json.dumps(info, indent=2) + "\n")
    return out


def reevaluate(scenario: str, episodes: int) -> Path:
    """Re-measure a shipped agent on the scenario as it is now: its own rows and the rule-based ones (IDM, and
    the reference driver on S1-S5) on `episodes` evaluation seeds. Rows whose checkpoint is not kept (e.g. SAC
    of the same budget) cannot be re-run: they move to `evaluation.earlier`, with the version they were
    measured on, so that no table compares across versions."""
    from gtr2l.training.evaluate import RULE_METHODS

    spec = get_spec(scenario)
    out = pretrained_path(spec.name)
    js = out.with_suffix(".json")
    if not out.is_file() or not js.is_file():
        raise UserError(f"no shipped agent for {spec.name} ({out}); ship one with `main.py pretrained RUN_DIR`")
    info = json.loads(js.read_text())
    method = info["training"]["method"]
    before = info["evaluation"]
    entries: list[tuple[str, str | None]] = [(f"{method} (shield)", str(out))]
    if method == "gtr2l":
        entries.append(("gtr2l (no shield)", str(out)))
    rules = [m for m in RULE_METHODS if m in before["metrics"] or (m == "reference" and spec.paper_index <= 5)]
    entries += [(m, None) for m in rules]
    metrics = evaluate_methods(spec, info["training"]["flow"], entries, episodes)
    kept = {label: m for label, m in before["metrics"].items() if label not in metrics}
    earlier = dict(before.get("earlier", {}))
    if kept:
        trained_on = read_checkpoint(out).get("scenario_version") or 1
        earlier[f"version {evaluated_version(info, trained_on)}, {before['episodes']} episodes"] = kept
    info["evaluation"] = {
        "episodes": episodes,
        "episode_seeds": f"evaluate.episode_seeds(0, {episodes})",
        "scenario_version": spec.version,
        "metrics": metrics,
        **({"earlier": earlier} if earlier else {}),
    }
    info["note"] = note_after_reevaluation(info.get("note", ""), episodes, spec.version)
    if info.get("risk_calibration"):  # the agent's rows now include its calibrated shield
        info["risk_calibration"]["rows_reevaluated"] = True
        info["risk_calibration"]["rows"] = (
            f"the agent's rows were re-evaluated with this calibration on version {spec.version} "
            "(main.py pretrained --reevaluate)"
        )
    js.write_text(json.dumps(info, indent=2) + "\n")
    return out


def note_after_reevaluation(note: str, episodes: int, version: int) -> str:
    """The json's note with its evaluation size brought up to date (the rest of it stays as written)."""
    now = f"re-evaluated on {episodes} episodes of version {version} (main.py pretrained --reevaluate)"
    new, n = re.subn(
        r"(re-)?evaluated on \d+ (held-out )?episodes( of version \d+ \(main\.py pretrained --reevaluate\))?", now, note
    )
    return new if n else (f"{note}; {now}" if note else now)


def write_readme() -> Path:
    """gtr2l/pretrained/README.md: one table of every shipped agent's budget and metrics, from the jsons."""
    lines = [
        "# Shipped agents",
        "",
        "Trained GTR2L checkpoints (policy + critics + world model + barrier; `gtr2l.agents.load_agent`), one per",
        "scenario, each with `<scenario>.json` beside it: the exact training command and budget and the evaluation",
        "on fresh episode seeds (run seed 0 of `main.py evaluate`; 20 or 40 episodes, the note under each scenario",
        "says), next to IDM and SAC trained with the same budget, on those same seeds. Written by",
        "`python main.py pretrained RUN_DIR --compare idm sac:RUN`. Each agent is one training seed of",
        "300-1000 episodes on a shared 2-core CPU (the paper trains 1000 episodes over several seeds): read the",
        "numbers as such.",
        "",
        "Scenario version: the one the agent was trained on, the one its rows were measured on (`main.py pretrained",
        "--reevaluate SCENARIO` re-measures the agent's and the rule-based rows on the current one), and the current",
        "one; rows that could not be re-run keep the version they were measured on. Target:",
        "issue 15's held-out target for a shipped agent (`SHIPPING_TARGETS`; S1-S3 SR >= 0.95 and CR <= 0.03, S4-S6",
        "SR >= 0.9), checked on the agent's own row; the app says when an agent misses it.",
        "",
        "| scenario | version (trained / evaluated / now) | training (episodes / env steps / wall) | method | DS | SR | CR | VR | "
        "mean speed (m/s) | mean abs acc (m/s²) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for js in sorted(PRETRAINED_DIR.glob("*.json")):
        info = json.loads(js.read_text())
        t = info["training"]
        spec = get_spec(t["scenario"])
        trained_on = read_checkpoint(js.with_suffix(".pt")).get("scenario_version") or 1
        budget = f"{t['episodes']} / {t['env_steps']} / {t['wall_s'] / 60:.0f} min"
        evaluated_on = evaluated_version(info, trained_on)
        rows = [(label, m) for label, m in info["evaluation"]["metrics"].items()]
        for when, old_rows in info["evaluation"].get("earlier", {}).items():
            rows += [(f"{label} ({when}, not re-measured)", m) for label, m in old_rows.items()]
        for label, m in rows:
            v = m["mean"]
            lines.append(
                f"| {t['scenario']} | {trained_on} / {evaluated_on} / {spec.version} | {budget} | {label} | "
                f"{v['DS']:.2f} | {v['SR']:.2f} | {v['CR']:.2f} | {v['VR']:.2f} | {v['speed']:.1f} | "
                f"{v['abs_acc']:.2f} |"
            )
        shortfall = target_shortfall(spec, agent_metrics(info))
        verdict = f"misses its target ({shortfall})" if shortfall else "meets its target"
        if trained_on < spec.version:
            verdict += f"; trained on version {trained_on}, the scenario is at {spec.version}"
        if evaluated_on < spec.version:
            verdict += f"; evaluated on version {evaluated_on}"
        note = f"{info['note']}; " if info.get("note") else ""
        if info.get("risk_calibration"):
            c = info["risk_calibration"]
            note += (
                f"risk calibrated ({c['reading']}, P(collision within {c['horizon_s']:g} s), alarm above "
                f"{c['alarm_threshold']:.2f} for {c['target_false_alarms_per_min']:g} false alarms / min, shield "
                f"above {c['shield_threshold']:.2f}); "
            )
            if not c.get("rows_reevaluated", True):
                note += "its rows were measured before the calibration; "
        lines.append(f"| | | | *{note}{verdict}* | | | | | | |")
    lines += ["", "Commands:", ""]
    for js in sorted(PRETRAINED_DIR.glob("*.json")):
        info = json.loads(js.read_text())
        lines.append(f"- `{js.stem}`: `{info['training']['command']}`")
        calibration_command = (info.get("risk_calibration") or {}).get("command")
        if calibration_command:
            lines.append(f"  risk calibration: `{calibration_command}`")
    path = PRETRAINED_DIR / "README.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "run_dir", type=Path, nargs="?", default=None, help="a training run folder (runs/<method>-<scenario>/seed-...)"
    )
    p.add_argument(
        "--calibrated",
        type=Path,
        default=None,
        metavar="FILE",
        help="instead of a run: ship this calibrated copy of a shipped agent (main.py risk-quality --write-checkpoint)",
    )
    p.add_argument("--calibration-command", default="", help="the risk-quality command that wrote --calibrated")
    p.add_argument(
        "--reevaluate",
        default=None,
        metavar="SCENARIO",
        help="instead of a run: re-measure the shipped agent of SCENARIO (and IDM / the reference driver) on the "
        "scenario as it is now, on --episodes evaluation seeds",
    )
    p.add_argument("--episodes", type=int, default=20, help="evaluation episodes on fresh seeds")
    p.add_argument("--compare", nargs="*", default=["idm"], help="idm and/or METHOD:RUN_DIR of a baseline run")
    p.add_argument("--note", default="", help="free text stored in the json (e.g. 'briefly trained')")


def run(args: argparse.Namespace) -> int:
    """`main.py pretrained`: export the run's agent, evaluate it beside --compare, rewrite the README table."""
    torch.set_num_threads(1)
    if sum(x is not None for x in (args.run_dir, args.calibrated, args.reevaluate)) != 1:
        raise UserError("give one of: a training run folder, --calibrated FILE, --reevaluate SCENARIO")
    if args.reevaluate is not None:
        out = reevaluate(args.reevaluate, args.episodes)
        print(f"wrote {out.with_suffix('.json')}; table in {write_readme()}")
        return 0
    if args.calibrated is not None:
        out = install_calibrated(args.calibrated, args.calibration_command)
        print(f"wrote {out} and {out.with_suffix('.json')}; table in {write_readme()}")
        return 0
    out = export(args.run_dir, args.episodes, args.compare, args.note)
    print(json.dumps(json.loads(out.with_suffix(".json").read_text())["evaluation"]["metrics"], indent=1))
    print(f"wrote {out} and {out.with_suffix('.json')}; table in {write_readme()}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """`python -m gtr2l.training.pretrained`: the same command as `main.py pretrained`."""
    p = argparse.ArgumentParser(prog="python -m gtr2l.training.pretrained", description=__doc__.splitlines()[0])
    add_arguments(p)
    try:
        return run(p.parse_args(argv))
    except UserError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
