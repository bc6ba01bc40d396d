"""`main.py trial report PROTOCOL_OR_DIR`: the human-driver baseline next to agents on the same seeds.

Reads the measured drives of a protocol from the recordings index (app/recordings_index.py; each drive scored
by app/drive_scoring.py with the metric code agents are evaluated with, gtr2l/training/metrics.py), and drives
the agents on exactly the seeds the people drove: the shipped GTR2L checkpoint, SAC where `--sac` names a
checkpoint, IDM, and the reference driver (`--agents` picks). Agent drives run headless through the
same Session as a person's and are recorded beside the trial (`recordings/trials/<protocol>/agents/<method>/`),
so they are scored by the same code and reused by the next report.

Written to `--out` (default runs/trials/<protocol>/report/): `report.md` (tables per scenario, per participant
and pooled; statistics), `fig_8_9.png` (the paper's Fig. 8-9 layout: success rate, mean speed and mean |acc|
for S5 and S6), `fig_safety.png` (min TTC and S6 reaction time), `drives.csv` (every drive's values).

Statistics, each human group (one participant, and all pooled) against each agent:
- paired by seed (the same traffic): Wilcoxon signed-rank on the per-drive driving score, mean speed, mean
  |acc|, min TTC (capped at the TTC horizon) and reaction time, with the matched-pairs rank-biserial
  correlation as effect size (pooled humans: the participants' mean on each seed);
- rates (success, collision; per-drive 0/1): Welch's t-test (DESIGN.md §6), effect size Cohen's h.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gtr2l.errors import UserError
from gtr2l.training.metrics import ETA, EpisodeRecord, markdown_table, summarize

ALPHA = 0.05
MAX_PEOPLE_BOXES = 6  # up to this many participants, the plots show each beside the pooled humans
POOLED = "humans (pooled)"
PAIRED = (
    ("DS", "driving score", +1),
    ("speed", "mean speed", 0),
    ("abs_acc", "mean |acc|", -1),
    ("min_ttc", "min TTC", +1),
    ("reaction_time", "reaction time", -1),
)
RATES = (("success", "success rate", +1), ("collision", "collision rate", -1))


@dataclass
class DriveValues:
    """One scored drive as the report uses it."""

    group: str  # participant pseudonym or agent name
    scenario: str
    seed: int
    record: EpisodeRecord
    min_ttc: float
    reaction_time: float | None
    path: str

    def value(self, metric: str, v_max: float) -> float | None:
        from app.drive_scoring import TTC_HORIZON

        r = self.record
        return {
            "DS": ETA * r.success + (1 - ETA) * min(r.mean_speed / v_max, 1.0),
            "speed": r.mean_speed,
            "abs_acc": r.mean_abs_acc,
            "min_ttc": min(self.min_ttc, TTC_HORIZON),
            "reaction_time": self.reaction_time,
            "success": float(r.success),
            "collision": float(r.collision),
        }[metric]

    def rate(self, metric: str) -> float:
        """`value` of a rate metric ("success" or "collision": 0 or 1), which every drive has."""
        return float(getattr(self.record, metric))


def _values(row: dict, group: str) -> DriveValues:
    rec = EpisodeRecord(**json.loads(row["record"]))
    return DriveValues(
        group,
        row["scenario"],
        int(row["seed"]),
        rec,
        math.inf if row["min_ttc"] is None else row["min_ttc"],
        row["reaction_time"],
        row["path"],
    )


# -- which drives --------------------------------------------------------------------------------------------
def human_drives(target: str, recordings: Path) -> tuple[str, Path, list[DriveValues]]:
    """(protocol name, recordings root, measured drives) from a protocol file or a folder of trial recordings."""
    from app.protocol import FINISHED, MEASURED, load_protocol
    from app.recordings_index import RecordingsIndex, index_root
    from gtr2l.scenarios.registry import get_spec

    path = Path(target)
    if path.is_dir():
        root = index_root(path / "probe.mcap")
        under = path.resolve().relative_to(root).as_posix() + "/" if path.resolve() != root else ""
        rows = [r for r in RecordingsIndex(root).rows(full=True) if r["path"].startswith(under) and r["protocol"]]
        names = sorted({r["protocol"] for r in rows})
        if len(names) != 1:
            raise UserError(
                f"{path} holds drives of {len(names)} protocols ({', '.join(names) or 'none'}); "
                "pass one protocol's folder (recordings/trials/<protocol>) or its TOML file"
            )
        name = names[0]
    else:
        name, root = load_protocol(target).name, recordings.resolve()
        rows = RecordingsIndex(root).rows(full=True, protocol=name)
    measured = [r for r in rows if r["phase"] == MEASURED and r["outcome"] in FINISHED and r["record"]]
    stale = sorted(
        {
            f"{r['scenario']} v{_version(json.loads(r['metadata']))}"
            for r in measured
            if _version(json.loads(r["metadata"])) != str(get_spec(r["scenario"]).version)
        }
    )
    if stale:
        raise UserError(
            f"drives of protocol {name} were recorded on older scenario versions ({', '.join(stale)}) "
            "than the agents would drive now; report them with the software they were recorded with, "
            "or run the protocol again under a new name"
        )
    latest: dict[tuple, dict] = {}
    for r in sorted(measured, key=lambda r: r["path"]):  # a drive redone after an interruption: its finished one
        latest.setdefault((r["participant"], r["drive"]), r)
    if not latest:
        raise UserError(
            f"no finished measured drives of protocol {name} under {root}; run "
            f"`main.py trial run {target} --participant P01` first"
        )
    return name, root, [_values(r, r["participant"]) for r in latest.values()]


AGENTS = ("gtr2l", "sac", "idm", "reference")


def agent_drives(
    protocol: str,
    root: Path,
    seeds: dict[str, list[int]],
    sac: dict[str, Path],
    agents: tuple[str, ...] = AGENTS,
    log=print,
) -> tuple[list[DriveValues], list[str]]:
    """Every agent on every (scenario, seed) the people drove, recorded once and reused; and notes on skipped ones."""
    from app.recordings_index import RecordingsIndex

    index = RecordingsIndex(root)
    notes: list[str] = []
    out: list[DriveValues] = []
    for scenario, scenario_seeds in seeds.items():
        methods: dict[str, Path | None] = {}
        gtr2l = Path(__file__).resolve().parent.parent / "gtr2l" / "pretrained" / f"{scenario}.pt"
        if "gtr2l" in agents:
            if gtr2l.is_file():
                methods["gtr2l"] = gtr2l
            else:
                notes.append(f"{scenario}: no shipped GTR2L checkpoint, GTR2L not compared")
        if "sac" in agents and scenario in sac:
            methods["sac"] = sac[scenario]
        methods.update({m: None for m in ("idm", "reference") if m in agents})
        for method, checkpoint in methods.items():
            have = _agent_rows(index, protocol, scenario, method, checkpoint)
            missing = [s for s in scenario_seeds if s not in have]
            if missing:
                log(f"{method} on {scenario}: driving {len(missing)} seed(s)")
                for seed in missing:
                    _drive_agent(protocol, root, scenario, seed, method, checkpoint)
                index.refresh()
                have = _agent_rows(index, protocol, scenario, method, checkpoint)
            out += [_values(have[s], method) for s in scenario_seeds if s in have]
    return out, sorted(set(notes))


def _agent_rows(index, protocol: str, scenario: str, method: str, checkpoint: Path | None) -> dict[int, dict]:
    """The finished recorded drives of this agent (and checkpoint) on this scenario as it is now, by seed."""
    from gtr2l.scenarios.registry import get_spec

    version = str(get_spec(scenario).version)
    have: dict[int, dict] = {}
    for r in index.rows(protocol=protocol, phase="agent", driver=method, scenario=scenario, refresh=False, full=True):
        md = json.loads(r["metadata"])
        if r["record"] and md.get("checkpoint", "") == str(checkpoint or "") and _version(md) == version:
            have.setdefault(int(r["seed"]), r)
    return have


def _version(metadata: dict) -> str:
    """The scenario version a drive was recorded on (recordings from before versions existed: 1)."""
    return metadata.get("scenario_version") or "1"


def _drive_agent(protocol: str, root: Path, scenario: str, seed: int, method: str, checkpoint: Path | None) -> None:
    """One headless agent drive through the app's Session, recorded with the trial's metadata."""
    import gtr2l
    from app.recorder import Recorder, checkpoint_sha256, recording_path
    from app.session import Session
    from drivers import make_driver
    from gtr2l.scenarios.registry import get_spec

    spec = get_spec(scenario)
    driver = make_driver("agent", spec, checkpoint=checkpoint) if checkpoint else make_driver(method, spec)
    folder = root / "trials" / protocol / "agents" / method

    def factory(spec, flow, seed, driver_name, road_map):
        md = {
            "scenario": spec.name,
            "scenario_version": str(spec.version),
            "flow": str(flow),
            "seed": str(seed),
            "driver": method,
            "participant": "",
            "software_version": gtr2l.__version__,
            "checkpoint": str(checkpoint or ""),
            "checkpoint_sha256": checkpoint_sha256(checkpoint),
            "trial_protocol": protocol,
            "trial_phase": "agent",
        }
        return Recorder(recording_path(spec.name, method, seed, folder).resolve(), road_map, md)

    session = Session(spec, None, seed, driver, (), factory)
    try:
        while not session.done:
            session.step()
    finally:
        session.close()


# -- statistics ------------------------------------------------------------------------------------------------
@dataclass
class Comparison:
    group: str
    agent: str
    scenario: str  # a scenario name or "all"
    metric: str
    test: str
    n: int
    human: float
    other: float
    p: float
    effect: float
    effect_name: str
    sign: int  # +1 higher is better, -1 lower is better, 0 neither

    @property
    def verdict(self) -> str:
        if self.p >= ALPHA or self.sign == 0 or self.human == self.other:
            return ""
        return "better" if (self.human - self.other) * self.sign > 0 else "worse"


def wilcoxon(a: list[float], b: list[float]) -> tuple[float, float]:
    """(two-sided p, matched-pairs rank-biserial r) of paired samples; p = 1 when every pair is equal."""
    from scipy import stats

    d = np.asarray(a, float) - np.asarray(b, float)
    d = d[d != 0]
    if len(d) == 0:
        return 1.0, 0.0
    ranks = stats.rankdata(np.abs(d))
    r = float((ranks[d > 0].sum() - ranks[d < 0].sum()) / ranks.sum())
    p = float(stats.wilcoxon(d).pvalue)
    return (1.0 if math.isnan(p) else p), r


def cohens_h(p1: float, p2: float) -> float:
    return 2 * math.asin(math.sqrt(p1)) - 2 * math.asin(math.sqrt(p2))


def compare(humans: list[DriveValues], agents: list[DriveValues], v_max: dict[str, float]) -> list[Comparison]:
    """Every human group against every agent, per scenario and over all scenarios (see the module docstring)."""
    from gtr2l.training.metrics import welch_t_test

    groups: dict[str, list[DriveValues]] = defaultdict(list)
    for d in humans:
        groups[d.group].append(d)
    if len(groups) > 1:
        groups[POOLED] = list(humans)
    by_agent: dict[str, list[DriveValues]] = defaultdict(list)
    for d in agents:
        by_agent[d.group].append(d)
    scenarios = sorted({d.scenario for d in humans})
    out = []
    for group, drives in groups.items():
        for agent, adrives in by_agent.items():
            for scope in [*scenarios, "all"] if len(scenarios) > 1 else scenarios:
                hs = [d for d in drives if scope in ("all", d.scenario)]
                ags = {(d.scenario, d.seed): d for d in adrives if scope in ("all", d.scenario)}
                for metric, _, sign in PAIRED:
                    per_seed: dict[tuple, list[float]] = defaultdict(list)
                    for d in hs:
                        v = d.value(metric, v_max[d.scenario])
                        if v is not None:
                            per_seed[(d.scenario, d.seed)].append(v)
                    agent_value = {
                        k: v for k in per_seed if k in ags and (v := ags[k].value(metric, v_max[k[0]])) is not None
                    }
                    keys = list(agent_value)
                    if len(keys) < 2:
                        continue
                    a = [float(np.mean(per_seed[k])) for k in keys]
                    b = [float(agent_value[k]) for k in keys]
                    p, r = wilcoxon(a, b)
                    out.append(
                        Comparison(
                            group,
                            agent,
                            scope,
                            metric,
                            "Wilcoxon",
                            len(keys),
                            float(np.mean(a)),
                            float(np.mean(b)),
                            p,
                            r,
                            "r",
                            sign,
                        )
                    )
                for metric, _, sign in RATES:
                    a = [d.rate(metric) for d in hs]
                    b = [d.rate(metric) for d in ags.values()]
                    if len(a) < 2 or len(b) < 2:
                        continue
                    _, p = welch_t_test(a, b)
                    ma, mb = float(np.mean(a)), float(np.mean(b))
                    if ma == mb:
                        p = 1.0
                    out.append(
                        Comparison(
                            group,
                            agent,
                            scope,
                            metric,
                            "Welch",
                            len(a) + len(b),
                            ma,
                            mb,
                            p,
                            cohens_h(ma, mb),
                            "h",
                            sign,
                        )
                    )
    return out


# -- figures ---------------------------------------------------------------------------------------------------
def _bootstrap_rates(values: list[float], n: int = 1000, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    x = np.asarray(values, float)
    return x[rng.integers(0, len(x), size=(n, len(x)))].mean(axis=1)


def plot(out: Path, humans: list[DriveValues], agents: list[DriveValues], v_max: dict[str, float]) -> list[Path]:
    """fig_8_9.png (rows SR, mean speed, mean |acc|; a column per scenario) and fig_safety.png (min TTC,
    reaction time). Boxes: per-drive values; for SR the bootstrap distribution over the group's drives. "humans"
    pools every participant; with a few participants each also has a box."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gtr2l.scenarios.registry import SCENARIOS

    scenarios = sorted({d.scenario for d in humans}, key=lambda s: SCENARIOS[s].paper_index)
    people = sorted({d.group for d in humans})
    people = people if 1 < len(people) <= MAX_PEOPLE_BOXES else []  # a box each, beside the pooled one

    def groups(scenario: str) -> dict[str, list[DriveValues]]:
        g = {"humans": [d for d in humans if d.scenario == scenario]}
        for name in people:
            g[name] = [d for d in humans if d.scenario == scenario and d.group == name]
        for name in sorted({d.group for d in agents}):
            g[name] = [d for d in agents if d.scenario == scenario and d.group == name]
        return g

    def draw(rows, name: str) -> Path:
        fig, axes = plt.subplots(
            len(rows), len(scenarios), figsize=(4.2 * len(scenarios), 3.0 * len(rows)), squeeze=False
        )
        letters = iter("abcdefghijkl")
        for i, (metric, title) in enumerate(rows):
            for j, scenario in enumerate(scenarios):
                ax = axes[i][j]
                data, names = [], []
                for label, drives in groups(scenario).items():
                    vals: np.ndarray | list[float]
                    if metric == "success":
                        vals = _bootstrap_rates([d.rate("success") for d in drives]) if drives else []
                    else:
                        vals = [v for d in drives if (v := d.value(metric, v_max[scenario])) is not None]
                    if len(vals):
                        data.append(vals)
                        names.append(label)
                if data:
                    ax.boxplot(data, tick_labels=names, showmeans=True)
                else:  # e.g. reaction times where the scenario has no emergencies
                    ax.text(0.5, 0.5, "no values", ha="center", va="center", transform=ax.transAxes, color="grey")
                    ax.set_xticks([])
                    ax.set_yticks([])
                ax.set_title(f"({next(letters)}) S{SCENARIOS[scenario].paper_index} {scenario}: {title}", fontsize=10)
                ax.tick_params(axis="x", labelsize=8, rotation=20)
                ax.grid(axis="y", alpha=0.3)
        fig.tight_layout()
        path = out / name
        fig.savefig(path, dpi=110)
        plt.close(fig)
        return path

    return [
        draw(
            [("success", "success rate"), ("speed", "mean speed (m/s)"), ("abs_acc", "mean |acc| (m/s²)")],
            "fig_8_9.png",
        ),
        draw([("min_ttc", "min TTC (s, capped)"), ("reaction_time", "reaction time (s)")], "fig_safety.png"),
    ]


# -- the report ------------------------------------------------------------------------------------------------
def _fmt(v: float | None, digits: int = 2) -> str:
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.{digits}f}"


def scenario_table(scenario: str, humans: list[DriveValues], agents: list[DriveValues], v_max: float) -> str:
    """The paper's metrics (mean (std)) per participant, pooled and per agent, plus min TTC and reaction time."""
    from app.drive_scoring import NEAR_MISS_TTC

    rows: list[tuple[str, list[DriveValues]]] = []
    people = sorted({d.group for d in humans})
    for p in people:
        rows.append((p, [d for d in humans if d.group == p]))
    for a in sorted({d.group for d in agents}):
        rows.append((a, [d for d in agents if d.group == a]))
    summaries = []
    for name, drives in rows:
        summaries.append(summarize(name, scenario, {0: [d.record for d in drives]}, v_max))
    if len(people) > 1:
        by_person = {i: [d.record for d in humans if d.group == p] for i, p in enumerate(people)}
        summaries.insert(len(people), summarize(POOLED, scenario, by_person, v_max))
        rows.insert(len(people), (POOLED, list(humans)))
    table = markdown_table(summaries)
    extra = [
        "",
        "| group | drives | min TTC median (s) | near misses (TTC < 1.5 s) | reaction time median (s) |",
        "|---|---|---|---|---|",
    ]
    for name, drives in rows:
        ttc = [d.min_ttc for d in drives]
        rts = [d.reaction_time for d in drives if d.reaction_time is not None]
        extra.append(
            f"| {name} | {len(drives)} | {_fmt(float(np.median(ttc)))} | "
            f"{sum(t < NEAR_MISS_TTC for t in ttc)} / {len(drives)} | "
            f"{_fmt(float(np.median(rts))) if rts else '-'} |"
        )
    return table + "\n" + "\n".join(extra)


def write_report(
    out: Path,
    protocol: str,
    humans: list[DriveValues],
    agents: list[DriveValues],
    comparisons: list[Comparison],
    figures: list[Path],
    notes: list[str],
) -> Path:
    from gtr2l.scenarios.registry import SCENARIOS

    names = {m: t.replace("|", "\\|") for m, t, _ in (*PAIRED, *RATES)}  # Markdown tables: \| is a literal bar
    people = sorted({d.group for d in humans})
    lines = [
        f"# Trial report: {protocol}",
        "",
        f"{len(people)} participant(s) ({', '.join(people)}), {len(humans)} measured drives; agents on the same "
        f"seeds: {', '.join(sorted({d.group for d in agents})) or 'none'}.",
        "",
        "Every drive is scored from its recording with the metric code agents are evaluated with "
        "(gtr2l/training/metrics.py; DS, SR, CR, VR over windows of 10 drives; speed and |acc| per drive). "
        "Min TTC: constant-velocity box-to-box time-to-collision, capped at 10 s. Reaction time (S6): "
        "emergency onset to the first braking command.",
        "",
    ]
    for n in notes:
        lines.append(f"- note: {n}")
    scenarios = sorted({d.scenario for d in humans}, key=lambda s: SCENARIOS[s].paper_index)
    for s in scenarios:
        spec = SCENARIOS[s]
        lines += [
            "",
            f"## S{spec.paper_index} {s}",
            "",
            scenario_table(
                s, [d for d in humans if d.scenario == s], [d for d in agents if d.scenario == s], spec.v_max
            ),
        ]
    lines += [
        "",
        "## Statistics",
        "",
        f"Paired by seed: Wilcoxon signed-rank (effect: matched-pairs rank-biserial r); rates: Welch's t-test "
        f"(effect: Cohen's h). Verdict at p < {ALPHA} in the direction that is safer / better for the person.",
        "",
        "| group | vs | scope | metric | test | n | group value | agent value | p | effect | verdict |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for c in comparisons:
        lines.append(
            f"| {c.group} | {c.agent} | {c.scenario} | {names[c.metric]} | {c.test} | {c.n} | "
            f"{_fmt(c.human, 3)} | {_fmt(c.other, 3)} | {c.p:.2g} | {c.effect_name} = {c.effect:+.2f} | "
            f"{c.verdict} |"
        )
    lines += ["", "## In short", ""]
    for group in [*people, POOLED] if len(people) > 1 else people:
        worse = sorted(
            {
                f"{c.agent} ({names[c.metric]}, {c.scenario})"
                for c in comparisons
                if c.group == group and c.verdict == "worse"
            }
        )
        lines.append(
            f"- **{group}**: "
            + (
                "significantly worse than " + "; ".join(worse)
                if worse
                else "not significantly worse than any agent on any metric"
            )
        )
    lines += ["", "## Figures", ""] + [f"![{p.stem}]({p.name})" for p in figures]
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def write_drives_csv(out: Path, drives: list[DriveValues]) -> None:
    with open(out / "drives.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(
            [
                "group",
                "scenario",
                "seed",
                "success",
                "collision",
                "violation",
                "mean_speed",
                "mean_abs_acc",
                "min_ttc",
                "reaction_time",
                "recording",
            ]
        )
        for d in drives:
            r = d.record
            w.writerow(
                [
                    d.group,
                    d.scenario,
                    d.seed,
                    int(r.success),
                    int(r.collision),
                    int(r.violation),
                    f"{r.mean_speed:.4f}",
                    f"{r.mean_abs_acc:.4f}",
                    _fmt(d.min_ttc, 3),
                    _fmt(d.reaction_time, 2),
                    d.path,
                ]
            )


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("target", help="protocol TOML (or its name) or a folder of its recordings")
    parser.add_argument("--recordings", type=Path, default=Path("recordings"), help="recordings folder (with a TOML)")
    parser.add_argument("--out", type=Path, default=None, help="output folder (default runs/trials/<protocol>/report)")
    parser.add_argument(
        "--sac",
        action="append",
        default=[],
        metavar="SCENARIO=CHECKPOINT",
        help="also compare a SAC checkpoint on that scenario (repeat per scenario)",
    )
    parser.add_argument(
        "--agents",
        default=",".join(AGENTS),
        help=f"agents to compare, comma-separated (default: {','.join(AGENTS)}; sac needs --sac)",
    )
    parser.add_argument("--no-agents", action="store_true", help="only the people's tables, no agent comparison")


def run(args: argparse.Namespace) -> int:
    from gtr2l.scenarios.registry import SCENARIOS, get_spec

    sac: dict[str, Path] = {}
    for item in args.sac:
        scenario, _, ckpt = item.partition("=")
        if not ckpt or not Path(ckpt).is_file():
            raise UserError(
                f"--sac {item!r}: write SCENARIO=CHECKPOINT with an existing file "
                "(e.g. highway=runs/sac-highway/seed-0-.../final.pt)"
            )
        sac[get_spec(scenario).name] = Path(ckpt)
    agents_wanted = tuple(a.strip() for a in args.agents.split(",") if a.strip())
    if unknown := sorted(set(agents_wanted) - set(AGENTS)):
        raise UserError(f"--agents: unknown {', '.join(unknown)}; choose from {', '.join(AGENTS)}")
    protocol, root, humans = human_drives(args.target, args.recordings)
    seeds: dict[str, list[int]] = defaultdict(list)
    for d in sorted(humans, key=lambda d: d.seed):
        if d.seed not in seeds[d.scenario]:
            seeds[d.scenario].append(d.seed)
    agents, notes = ([], []) if args.no_agents else agent_drives(protocol, root, dict(seeds), sac, agents_wanted)
    v_max = {s: SCENARIOS[s].v_max for s in seeds}
    out = args.out or Path("runs") / "trials" / protocol / "report"
    out.mkdir(parents=True, exist_ok=True)
    comparisons = compare(humans, agents, v_max) if agents else []
    figures = plot(out, humans, agents, v_max)
    write_drives_csv(out, humans + agents)
    path = write_report(out, protocol, humans, agents, comparisons, figures, notes)
    print(path.read_text())
    print(f"wrote {path}, {', '.join(str(f) for f in figures)} and {out / 'drives.csv'}")
    return 0
