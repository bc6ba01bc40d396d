"""`main.py experiment GRID.toml`: a grid of training runs, each one Ray task, resumable, with a live view.

    python main.py experiment experiments/paper-sumo.toml               # local Ray on this machine's cores
    python main.py experiment experiments/paper-sumo.toml --workers 2   # at most 2 runs at a time
    python main.py experiment experiments/ablation.toml --address auto  # join a running Ray cluster
    python main.py experiment experiments/paper-sumo.toml --only 'two-signals-flow2/*' --list

A grid file names the experiment and lists groups; each group is methods × scenarios × flows × seeds at one
budget, with optional agent overrides (`set`, the keys of `main.py train --set`) and named variants (ablations):

    name = "ablation"                  # output: runs/experiments/ablation/
    seeds = [0, 1]                     # run seeds (defaults for every group)
    episodes = 1000                    # training episodes per run
    validation_episodes = 20           # per run, on validation seeds (model selection)
    test_episodes = 50                 # per run, on test seeds (what the report's Table III shows)
    [[group]]
    methods = ["gtr2l"]
    scenarios = ["composite"]
    flows = ["mixed"]                  # omitted: each scenario's default flow
    set = { batch_size = 64 }          # learned methods only
    variants = { "Full" = {}, "w/o AH" = { adaptive_horizon = false } }

Each run lives in ``runs/experiments/<name>/<scenario>[-flow<flow>]/<label>/seed-<n>/`` with what
`main.py train` writes there (config.json, progress.csv, latest.pt, final.pt, training.png) plus run.log (its
output and any traceback), train-/validation-/test-episodes.csv and result.json, written last: a run with a
result.json for its budget is finished and a rerun skips it; any other run resumes from its latest.pt. The
rule-based methods (idm, reference) do not learn: they drive the same training episodes (so Table II compares
everyone on identical traffic) and are then evaluated like the others; learned methods act deterministically
from final.pt, GTR2L with its test-time risk shield.

Episode seeds of run seed n (n in 0..99), three disjoint ranges, written into each run's config.json:
  training     n·100,000 + i          for i < episodes        (`train.episode_seed`; below 10,000,000)
  test         10,000,000 + 1000·n + i for i < test_episodes   (`evaluate.episode_seeds`, as `main.py evaluate`)
  validation   20,000,000 + 1000·n + i for i < validation_episodes
Every method with run seed n faces the same episodes in each range, so comparisons are paired per seed.

libsumo hosts one simulation per process: every task runs in a fresh Ray worker process that exits after it
(max_calls=1), so no two runs share a simulator. With `--address`, the output folder must be on a file system
every node sees, and a cluster with token authentication (Ray 2.60's local clusters generate one in
~/.ray/auth_token) is joined with RAY_AUTH_MODE=token set.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import fnmatch
import json
import os
import re
import socket
import time
import tomllib
import traceback
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from gtr2l.errors import UserError
from gtr2l.training.evaluate import RULE_METHODS  # no training and no checkpoint

VALIDATION_SEED_BASE = 20_000_000
MAX_RUN_SEED = 99  # keeps training seeds (n·100,000 + i) below the test range at 10,000,000
MAX_EPISODES = 100_000  # training episodes per run: one run seed's share of the training range
MAX_EVAL_EPISODES = 1000  # evaluation episodes per run seed in each evaluation range
METHOD_NAMES = {
    "gtr2l": "GTR2L",
    "sac": "SAC",
    "sac-lag": "SAC-Lag",
    "smbpo": "SMBPO",
    "fni-rl": "FNI-RL",
    "idm": "IDM",
    "reference": "Reference",
}
RESULT_NAME = "result.json"
LOG_NAME = "run.log"
GRID_COPY = "grid.toml"
TOP_KEYS = {"name", "seeds", "episodes", "validation_episodes", "test_episodes", "set", "group"}
GROUP_KEYS = {"methods", "scenarios", "flows", "seeds", "episodes", "set", "variants"}


def validation_seeds(run_seed: int, episodes: int) -> list[int]:
    return [VALIDATION_SEED_BASE + 1000 * run_seed + i for i in range(episodes)]


@dataclass(frozen=True)
class RunSpec:
    """One cell of the grid: a method (maybe a named variant) on one scenario/flow with one seed and budget."""

    method: str
    scenario: str
    flow: str
    seed: int
    episodes: int
    validation_episodes: int
    test_episodes: int
    overrides: dict[str, Any] = field(default_factory=dict, hash=False)
    variant: str | None = None

    @property
    def label(self) -> str:
        """The name a table shows: the variant's, else the method's."""
        return self.variant or METHOD_NAMES.get(self.method, self.method)

    @property
    def config_name(self) -> str:
        """The scenario, with its flow where it has several (S1-S4)."""
        return self.scenario if self.flow == "default" else f"{self.scenario}-flow{self.flow}"

    @property
    def rel_dir(self) -> Path:
        slug = re.sub(r"[^a-z0-9]+", "-", self.label.lower()).strip("-")
        return Path(self.config_name) / slug / f"seed-{self.seed}"

    @property
    def learned(self) -> bool:
        return self.method not in RULE_METHODS

    def seed_ranges(self) -> dict[str, list[int]]:
        """First and last episode seed of each range (both inclusive)."""
        from gtr2l.training.evaluate import episode_seeds
        from gtr2l.training.train import episode_seed

        test, val = episode_seeds(self.seed, self.test_episodes), validation_seeds(self.seed, self.validation_episodes)
        return {
            "train": [episode_seed(self.seed, 0), episode_seed(self.seed, self.episodes - 1)],
            "validation": [val[0], val[-1]],
            "test": [test[0], test[-1]],
        }


@dataclass
class Grid:
    name: str
    runs: list[RunSpec]
    source: Path


# -- grid files ---------------------------------------------------------------------------------------------------
def load_grid(path: Path) -> Grid:
    """Parse and check a grid file; every problem is one UserError naming the key and the fix."""
    path = Path(path)
    if not path.is_file():
        raise UserError(f"grid file {path} not found; pass a TOML grid such as experiments/smoke.toml")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as err:
        raise UserError(f"{path} is not valid TOML ({err}); fix that line") from None
    where = str(path)
    _check_keys(data, TOP_KEYS, where)
    name = data.get("name")
    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9._-]*", name):
        raise UserError(f'{path}: `name` must be a folder name like "paper-sumo" (letters, digits, . _ -)')
    groups = data.get("group")
    if not isinstance(groups, list) or not groups:
        raise UserError(f"{path}: no [[group]] tables; add at least one with methods and scenarios")
    runs: list[RunSpec] = []
    for k, group in enumerate(groups, 1):
        runs += _group_runs(group, data, f"{path} group {k}")
    seen: dict[Path, RunSpec] = {}
    for run in runs:
        if run.rel_dir in seen:
            raise UserError(
                f"{path}: run {run.rel_dir} is listed twice; give the groups distinct methods, "
                "scenarios, flows, seeds or variant names"
            )
        seen[run.rel_dir] = run
    return Grid(name, runs, path)


def _check_keys(table: dict, allowed: set[str], where: str) -> None:
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise UserError(f"{where}: unknown key(s) {unknown}; valid keys: {sorted(allowed)}")


def _int(value: Any, key: str, where: str, lo: int, hi: int) -> int:
    if not isinstance(value, int) or isinstance(value, bool) or not lo <= value <= hi:
        raise UserError(f"{where}: `{key}` must be a whole number from {lo} to {hi}, got {value!r}")
    return value


def _strings(value: Any, key: str, where: str) -> list[str]:
    if isinstance(value, (str, int)):
        value = [value]
    if not isinstance(value, list) or not value or not all(isinstance(v, (str, int)) for v in value):
        raise UserError(f"{where}: `{key}` must be a non-empty list of names, got {value!r}")
    return [str(v) for v in value]


def _group_runs(group: Any, top: dict, where: str) -> list[RunSpec]:
    from gtr2l.agents import METHODS
    from gtr2l.scenarios import SCENARIOS

    if not isinstance(group, dict):
        raise UserError(f"{where}: a [[group]] must be a table")
    _check_keys(group, GROUP_KEYS, where)
    methods = _strings(group.get("methods"), "methods", where)
    for m in methods:
        if m not in METHODS and m not in RULE_METHODS:
            raise UserError(f"{where}: unknown method {m!r}; choose from: {', '.join([*METHODS, *RULE_METHODS])}")
    scenarios = _strings(group.get("scenarios"), "scenarios", where)
    for s in scenarios:
        if s not in SCENARIOS:
            raise UserError(f"{where}: unknown scenario {s!r}; choose from: {', '.join(SCENARIOS)}")
    seeds = group.get("seeds", top.get("seeds", [0]))
    if not isinstance(seeds, list) or not seeds:
        raise UserError(f"{where}: `seeds` must be a non-empty list of run seeds, e.g. [0, 1, 2]")
    seeds = [_int(s, "seeds", where, 0, MAX_RUN_SEED) for s in seeds]
    episodes = _int(group.get("episodes", top.get("episodes", 1000)), "episodes", where, 1, MAX_EPISODES)
    val = _int(top.get("validation_episodes", 20), "validation_episodes", where, 1, MAX_EVAL_EPISODES)
    test = _int(top.get("test_episodes", 50), "test_episodes", where, 1, MAX_EVAL_EPISODES)
    base = {**_table(top.get("set", {}), "set", where), **_table(group.get("set", {}), "set", where)}
    variants = _table(group.get("variants", {}), "variants", where)
    variant_sets: dict[str | None, dict[str, Any]] = {
        name: _table(v, f"variants.{name}", where) for name, v in variants.items()
    } or {None: {}}
    runs = []
    for scenario in scenarios:
        flows = group.get("flows")
        flows = _strings(flows, "flows", where) if flows is not None else [SCENARIOS[scenario].flows[0]]
        for flow in flows:
            if flow not in SCENARIOS[scenario].flows:
                raise UserError(
                    f"{where}: unknown flow {flow!r} for scenario {scenario!r}; choose one of: "
                    f"{', '.join(SCENARIOS[scenario].flows)} (put scenarios with other flows in "
                    "their own group)"
                )
            for method in methods:
                for variant, extra in variant_sets.items():
                    overrides = {**base, **extra} if method not in RULE_METHODS else {}
                    if method not in RULE_METHODS:
                        _check_overrides(method, overrides, where)
                    runs += [
                        RunSpec(method, scenario, flow, seed, episodes, val, test, overrides, variant) for seed in seeds
                    ]
    return runs


def _table(value: Any, key: str, where: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise UserError(f"{where}: `{key}` must be a table, e.g. {key} = {{ batch_size = 64 }}")
    return dict(value)


def _check_overrides(method: str, overrides: dict[str, Any], where: str) -> None:
    from gtr2l.agents import agent_class
    from gtr2l.agents.sac import config_from_dict

    try:
        config_from_dict(agent_class(method).Config, {}, overrides)
    except (KeyError, TypeError, ValueError) as err:
        raise UserError(f"{where}: bad `set` for method {method!r}: {err.args[0] if err.args else err}") from None


# -- one run (inside its worker process) -----------------------------------------------------------------------
def is_finished(run: RunSpec, run_dir: Path) -> bool:
    """A result.json for this run's budget and evaluation sizes."""
    path = Path(run_dir) / RESULT_NAME
    if not path.is_file():
        return False
    try:
        got = json.loads(path.read_text())["run"]
    except (ValueError, KeyError):
        return False
    return all(got.get(k) == v for k, v in asdict(run).items())


def episodes_done(run_dir: Path) -> int:
    """Training episodes logged in progress.csv (the episode column of its last row)."""
    path = Path(run_dir) / "progress.csv"
    try:
        last = path.read_text().rstrip("\n").rsplit("\n", 1)[-1]
        return int(float(last.split(",", 1)[0]))
    except (OSError, ValueError):
        return 0


def execute_run(run: RunSpec, run_dir: str, command: str = "") -> dict[str, Any]:
    """Train (or resume) and evaluate one run in this process; its output and any traceback go to run.log.
    `command` is the experiment's command line, recorded in config.json (the worker's own is Ray's)."""
    run_dir_p = Path(run_dir)
    run_dir_p.mkdir(parents=True, exist_ok=True)
    with (
        (run_dir_p / LOG_NAME).open("a", buffering=1) as log,
        contextlib.redirect_stdout(log),
        contextlib.redirect_stderr(log),
    ):
        print(f"=== {time.strftime('%Y-%m-%d %H:%M:%S')} start on {socket.gethostname()} pid {os.getpid()}")
        try:
            result = _train_and_evaluate(run, run_dir_p, command)
        except BaseException:
            traceback.print_exc(file=log)
            raise
        print(f"=== {time.strftime('%Y-%m-%d %H:%M:%S')} finished")
    return result


def _train_and_evaluate(run: RunSpec, run_dir: Path, command: str) -> dict[str, Any]:
    import torch

    from gtr2l.scenarios import get_spec, make_env
    from gtr2l.training.evaluate import episode_seeds, evaluate_policy, make_policy
    from gtr2l.training.metrics import run_metrics, write_episodes_csv
    from gtr2l.training.train import FINAL_NAME

    torch.set_num_threads(1)
    t0 = time.perf_counter()
    spec = get_spec(run.scenario)
    env = make_env(run.scenario, flow=run.flow)
    try:
        if run.learned:
            trainer = _trainer(run, run_dir, spec, env)
            _note_experiment(run, run_dir, command)
            trainer.train(progress=False)
            records, checkpoint = trainer.records, str(run_dir / FINAL_NAME)
        else:
            records, checkpoint = _drive_training_episodes(run, run_dir, env, command), None
        write_episodes_csv(run_dir / "train-episodes.csv", {run.seed: records})
        result: dict[str, Any] = {
            "run": asdict(run),
            "train": run_metrics(records, spec.v_max),
            "TNC": int(sum(r.collision for r in records)),
        }
        for split, seeds in (
            ("validation", validation_seeds(run.seed, run.validation_episodes)),
            ("test", episode_seeds(run.seed, run.test_episodes)),
        ):
            policy = make_policy(run.method, env, checkpoint, shield=True)
            recs = evaluate_policy(env, policy, seeds, desc=split)
            write_episodes_csv(run_dir / f"{split}-episodes.csv", {run.seed: recs})
            result[split] = run_metrics(recs, spec.v_max)
            print(f"{split}: SR {result[split]['SR']:.3f} CR {result[split]['CR']:.3f} VR {result[split]['VR']:.3f}")
    finally:
        env.close()
    result["wall_s"] = round(time.perf_counter() - t0, 1)
    tmp = run_dir / (RESULT_NAME + ".tmp")
    tmp.write_text(json.dumps(result, indent=2) + "\n")
    tmp.replace(run_dir / RESULT_NAME)
    return result


def _trainer(run: RunSpec, run_dir: Path, spec, env):
    """The run's Trainer: resumed from latest.pt when there is one, else new."""
    from gtr2l.training.train import Trainer, resume_trainer

    if (run_dir / "latest.pt").is_file():
        trained_with = json.loads((run_dir / "config.json").read_text()).get("overrides")
        if trained_with != run.overrides:
            raise UserError(
                f"{run_dir} was trained with set {trained_with}, the grid now says {run.overrides}; "
                "move that folder away or give the changed run a new variant name"
            )
        print(f"resuming from latest.pt ({episodes_done(run_dir)} episodes logged) to {run.episodes}")
        return resume_trainer(run_dir, episodes=run.episodes, env=env, spec=spec)
    (run_dir / "progress.csv").unlink(missing_ok=True)  # rows of a start that never reached a checkpoint
    trainer = Trainer(run_dir, run.method, spec, run.flow, run.episodes, run.seed, run.overrides, env=env)
    trainer.write_config()
    return trainer


def _note_experiment(run: RunSpec, run_dir: Path, command: str) -> None:
    """Add the run's grid cell and its three episode-seed ranges to config.json."""
    path = run_dir / "config.json"
    cfg = json.loads(path.read_text())
    cfg["command"] = command
    cfg["experiment"] = {
        "label": run.label,
        "variant": run.variant,
        "validation_episodes": run.validation_episodes,
        "test_episodes": run.test_episodes,
        "episode_seeds": run.seed_ranges(),
    }
    path.write_text(json.dumps(cfg, indent=2, default=str) + "\n")


def _drive_training_episodes(run: RunSpec, run_dir: Path, env, command: str) -> list:
    """A rule-based method on the training episodes, logged per window like a trained one (no checkpoint:
    an interrupted one starts over)."""
    from gtr2l.training.evaluate import make_policy, run_episode
    from gtr2l.training.metrics import WINDOW, training_windows
    from gtr2l.training.train import episode_seed

    run_dir.mkdir(parents=True, exist_ok=True)
    cfg = {
        "method": run.method,
        "scenario": run.scenario,
        "flow": run.flow,
        "episodes": run.episodes,
        "seed": run.seed,
        "overrides": {},
    }
    (run_dir / "config.json").write_text(json.dumps(cfg, indent=2) + "\n")
    _note_experiment(run, run_dir, command)
    policy = make_policy(run.method, env, None, shield=False)
    records, t0 = [], time.perf_counter()
    for i in range(run.episodes):
        records.append(run_episode(env, policy, episode_seed(run.seed, i)))
        if len(records) % WINDOW == 0 or len(records) == run.episodes:
            rows = [{**row, "wall_s": ""} for row in training_windows(records, partial_tail=True)]
            rows[-1]["wall_s"] = round(time.perf_counter() - t0, 1)
            with (run_dir / "progress.csv").open("w", newline="") as fh:
                writer = csv.DictWriter(fh, fieldnames=[*rows[0]], extrasaction="ignore")
                writer.writeheader()
                writer.writerows(rows)
    return records


# -- the grid on Ray --------------------------------------------------------------------------------------------
@dataclass
class GridOutcome:
    done: list[RunSpec] = field(default_factory=list)
    skipped: list[RunSpec] = field(default_factory=list)
    failed: dict[RunSpec, str] = field(default_factory=dict)  # run -> one-line error


def select_runs(grid: Grid, only: list[str] | None) -> list[RunSpec]:
    """The runs whose folder (e.g. two-signals-flow2/gtr2l/seed-0) matches one of the `only` patterns."""
    if not only:
        return list(grid.runs)
    runs = [r for r in grid.runs if any(fnmatch.fnmatch(r.rel_dir.as_posix(), p) for p in only)]
    if not runs:
        raise UserError(
            f"--only {' '.join(only)} matches none of the {len(grid.runs)} runs of {grid.source}; "
            "patterns match folders like two-signals-flow2/gtr2l/seed-0 (see --list)"
        )
    return runs


def start_ray(workers: int | None, address: str | None) -> None:
    """Join `address`, or start a local Ray with `workers` CPUs (default: all cores); no-op if already up."""
    import ray

    if ray.is_initialized():
        return
    env = {"env_vars": {"TQDM_DISABLE": "1", "PYTHONHASHSEED": os.environ.get("PYTHONHASHSEED", "0")}}
    if address:
        try:
            ray.init(address=address, runtime_env=env, log_to_driver=False)
        except (ConnectionError, RuntimeError) as err:
            raise UserError(
                f"cannot join the Ray cluster at {address} ({_last_line(err)}); start one with "
                "`ray start --head` on its head node, check the address, and set RAY_AUTH_MODE=token "
                "where the cluster uses token authentication"
            ) from None
    else:
        ray.init(num_cpus=workers or os.cpu_count(), include_dashboard=False, log_to_driver=False, runtime_env=env)


def run_grid(
    grid: Grid,
    out_dir: Path,
    runs: list[RunSpec] | None = None,
    workers: int | None = None,
    address: str | None = None,
    progress: bool = True,
) -> GridOutcome:
    """Run every unfinished run of `grid` as a Ray task (one fresh worker process each) and wait for all;
    a run that raises is recorded with its log and the others go on."""
    from tqdm import tqdm

    out_dir = Path(out_dir).resolve()  # Ray workers need not share this process's working directory
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / GRID_COPY).write_text(grid.source.read_text())
    runs = list(grid.runs if runs is None else runs)
    outcome = GridOutcome()
    pending: list[RunSpec] = []
    for run in runs:
        (outcome.skipped if is_finished(run, out_dir / run.rel_dir) else pending).append(run)
    total = sum(r.episodes for r in runs)
    bar = tqdm(
        total=total,
        initial=sum(r.episodes for r in outcome.skipped),
        unit="ep",
        desc=grid.name,
        disable=not progress,
        dynamic_ncols=True,
    )
    if pending:
        import ray

        start_ray(workers, address)
        task = ray.remote(num_cpus=1, max_calls=1, max_retries=0)(execute_run)
        command = f"main.py experiment {grid.source}"
        started = time.time()  # a run whose run.log is newer has started in this session
        refs = {task.remote(run, str(out_dir / run.rel_dir), command): run for run in pending}
        write_status(out_dir, runs, outcome, pending)
        try:
            _wait(refs, started, out_dir, runs, outcome, bar)
        except KeyboardInterrupt:  # the workers stop with Ray; every run resumes from its last checkpoint
            bar.close()
            write_status(out_dir, runs, outcome, list(refs.values()))
            print(f"interrupted: {len(refs)} runs unfinished; the same command resumes them")
            raise
    bar.close()
    write_status(out_dir, runs, outcome, [])
    return outcome


def _wait(refs: dict, started: float, out_dir: Path, runs: list[RunSpec], outcome: GridOutcome, bar) -> None:
    """Collect results as runs end (removing them from `refs`), updating the live view every 2 s."""
    import ray

    while refs:
        ready, _ = ray.wait(list(refs), num_returns=1, timeout=2.0)
        for ref in ready:
            run = refs.pop(ref)
            log = out_dir / run.rel_dir / LOG_NAME
            try:
                result = ray.get(ref)
                outcome.done.append(run)
                test = result["test"]
                bar.write(
                    f"done    {run.rel_dir}  test SR {test['SR']:.2f} CR {test['CR']:.2f} "
                    f"({result['wall_s'] / 60:.1f} min)"
                )
            except Exception as err:  # noqa: BLE001 - any failure of one run is reported, the grid goes on
                outcome.failed[run] = _last_line(err)
                bar.write(f"FAILED  {run.rel_dir}: {outcome.failed[run]}\n        log: {log}")
        if ready:
            write_status(out_dir, runs, outcome, list(refs.values()))
        running = [r for r in refs.values() if _started_since(out_dir / r.rel_dir, started)]
        finished = outcome.skipped + outcome.done
        n = sum(r.episodes for r in finished) + sum(
            min(episodes_done(out_dir / r.rel_dir), r.episodes) for r in [*refs.values(), *outcome.failed]
        )
        bar.update(max(0, n - bar.n))
        bar.set_postfix_str(
            f"runs done {len(finished)}/{len(runs)}, running {len(running)}, "
            f"queued {len(refs) - len(running)}, failed {len(outcome.failed)}"
        )
        bar.refresh()


def _started_since(run_dir: Path, t: float) -> bool:
    try:
        return (run_dir / LOG_NAME).stat().st_mtime >= t
    except OSError:
        return False


def _last_line(err: Exception) -> str:
    """The error's own last line (Ray wraps a task's exception in its remote traceback)."""
    lines = [ln for ln in str(err).strip().splitlines() if ln.strip()]
    return lines[-1].strip() if lines else type(err).__name__


def write_status(out_dir: Path, runs: list[RunSpec], outcome: GridOutcome, pending: list[RunSpec]) -> None:
    """status.csv: every run of this invocation with its state (pending, done, skipped = finished before,
    failed), training episodes logged and log path; rewritten as runs end."""
    with (Path(out_dir) / "status.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(
            ["run", "method", "scenario", "flow", "seed", "variant", "status", "episodes", "budget", "log", "error"]
        )
        for run in runs:
            state = (
                "failed"
                if run in outcome.failed
                else "skipped"
                if run in outcome.skipped
                else "pending"
                if run in pending
                else "done"
            )
            w.writerow(
                [
                    run.rel_dir.as_posix(),
                    run.method,
                    run.scenario,
                    run.flow,
                    run.seed,
                    run.variant or "",
                    state,
                    episodes_done(Path(out_dir) / run.rel_dir),
                    run.episodes,
                    (run.rel_dir / LOG_NAME).as_posix(),
                    outcome.failed.get(run, ""),
                ]
            )


# -- command line ------------------------------------------------------------------------------------------------
def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("grid", type=Path, help="grid file, e.g. experiments/paper-sumo.toml")
    p.add_argument("--workers", type=int, default=None, help="local Ray: runs at a time (default: CPU cores)")
    p.add_argument("--address", default=None, help="join this Ray cluster (e.g. auto or host:6379) instead")
    p.add_argument("--out", type=Path, default=Path("runs/experiments"), help="parent folder of <name>/")
    p.add_argument(
        "--only",
        action="append",
        default=None,
        metavar="PATTERN",
        help="only runs whose folder matches, e.g. 'two-signals-flow2/*' (repeatable)",
    )
    p.add_argument("--list", action="store_true", help="list the runs and their state; run nothing")
    p.add_argument("--no-progress", action="store_true", help="no live progress bar")


def run(args: argparse.Namespace) -> int:
    grid = load_grid(args.grid)
    if args.workers is not None and args.workers < 1:
        raise UserError("--workers must be at least 1")
    out_dir = args.out / grid.name
    runs = select_runs(grid, args.only)
    if args.list:
        for r in runs:
            d = out_dir / r.rel_dir
            state = "finished" if is_finished(r, d) else f"{episodes_done(d)}/{r.episodes} episodes"
            print(f"{r.rel_dir.as_posix():<50} {state}")
        return 0
    outcome = run_grid(grid, out_dir, runs, workers=args.workers, address=args.address, progress=not args.no_progress)
    print(
        f"{grid.name}: {len(outcome.done)} runs finished now, {len(outcome.skipped)} already finished, "
        f"{len(outcome.failed)} failed; status in {out_dir / 'status.csv'}"
    )
    for run_, err in outcome.failed.items():
        print(f"  failed {run_.rel_dir}: {err} (log: {out_dir / run_.rel_dir / LOG_NAME})")
    print(f"report: python main.py report {out_dir}")
    return 1 if outcome.failed else 0
