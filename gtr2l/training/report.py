"""`main.py report EXPERIMENT_DIR`: the paper's tables, curves and statistics of one experiment folder.

    python main.py report runs/experiments/paper-sumo

Writes EXPERIMENT_DIR/report/: report.md with
  Table II    training: DS, SR, CR, VR over all training episodes and TNC (collisions during training), per
              config, mean (std) over seeds, and a summary column (the mean over configs of the means and of the
              stds, over the configs each method ran)
  Table III   held-out test seeds: DS, SR, CR, VR, mean speed, mean |acc| per config, mean (std) over seeds
  statistics  per config, on the test episodes: SR and CR with a 95% hierarchical bootstrap interval
              (resample seeds, then episodes within each seed) and Welch's t-test of GTR2L against each other
              method over the per-seed values (scipy); across configs, rliable's IQM with a stratified bootstrap
              interval over runs (resampled within each config)
  model selection  per config and learned method, the seed with the best validation SR, reported on test seeds
  ablation    for grids with variants: SR and CR over the last 10% of training, and Fig. 10
and the figures curves-<config>.png (SR, CR, VR, λ and the mean risk f against episode, mean ± std over seeds shaded: Fig. 6),
ablation-<config>.png, safety-<config>.png for S5-S6 (SR, mean speed and mean |acc| on test seeds: Fig. 9),
plus table2.csv and table3.csv. Only finished runs (result.json) enter the tables; the
curves also draw runs still in progress.
"""

from __future__ import annotations

import argparse
import csv
import json
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gtr2l.errors import UserError
from gtr2l.scenarios import get_spec
from gtr2l.training.experiment import GRID_COPY, RESULT_NAME, RunSpec, episodes_done, is_finished, load_grid
from gtr2l.training.metrics import (
    EpisodeRecord,
    Summary,
    markdown_table,
    read_episodes_csv,
    run_metrics,
    summarize,
    welch_t_test,
    write_csv,
)
from gtr2l.training.train import FINAL_NAME, read_progress

BOOTSTRAP = 2000  # resamples of every interval
TABLE2_METRICS = ("DS", "SR", "CR", "VR", "TNC")
ABLATION_TAIL = 0.1  # the ablation table's "final phase": the last 10% of training episodes
RATES = ("SR", "CR", "VR")


@dataclass
class Config:
    """One column of Table II: a scenario with one flow, and its runs by label (in grid order)."""

    scenario: str
    flow: str
    runs: dict[str, list[RunSpec]] = field(default_factory=dict)

    @property
    def name(self) -> str:
        return next(iter(self.runs.values()))[0].config_name

    @property
    def title(self) -> str:
        flow = "" if self.flow == "default" else f" flow {self.flow}"
        return f"S{get_spec(self.scenario).paper_index} {self.scenario}{flow}"

    @property
    def has_lights(self) -> bool:
        return get_spec(self.scenario).has_light_feature


class Experiment:
    """The runs of an experiment folder and what each finished one wrote."""

    def __init__(self, root: Path):
        self.root = Path(root)
        if not (self.root / GRID_COPY).is_file():
            raise UserError(
                f"{self.root} is not an experiment folder (no {GRID_COPY}); pass the folder that "
                "`main.py experiment GRID.toml` wrote, e.g. runs/experiments/smoke"
            )
        self.grid = load_grid(self.root / GRID_COPY)
        self.configs: dict[str, Config] = {}
        for run in self.grid.runs:
            cfg = self.configs.setdefault(run.config_name, Config(run.scenario, run.flow))
            cfg.runs.setdefault(run.label, []).append(run)
        self._episodes: dict[tuple[Path, str], list[EpisodeRecord]] = {}

    def dir(self, run: RunSpec) -> Path:
        return self.root / run.rel_dir

    def finished(self, runs: list[RunSpec]) -> list[RunSpec]:
        return [r for r in runs if is_finished(r, self.dir(r))]

    def records(self, run: RunSpec, split: str) -> list[EpisodeRecord]:
        key = (run.rel_dir, split)
        if key not in self._episodes:
            self._episodes[key] = read_episodes_csv(self.dir(run) / f"{split}-episodes.csv")[run.seed]
        return self._episodes[key]

    def result(self, run: RunSpec) -> dict:
        return json.loads((self.dir(run) / RESULT_NAME).read_text())

    def reference_label(self, cfg: Config) -> str | None:
        """What the statistics compare everyone with: the first GTR2L label (plain or a variant)."""
        return next((label for label, runs in cfg.runs.items() if runs[0].method == "gtr2l"), None)


# -- tables ---------------------------------------------------------------------------------------------------------
def cell(values: list[float], digits: int = 2) -> str:
    if not values:
        return "–"
    if len(values) == 1:
        return f"{values[0]:.{digits}f} (n=1)"
    return f"{np.mean(values):.{digits}f} ({np.std(values, ddof=1):.{digits}f})"


def table2(exp: Experiment) -> tuple[str, list[list]]:
    """Markdown Table II and its CSV rows (config, method, metric, mean, std, seeds)."""
    configs = list(exp.configs.values())
    labels = list(dict.fromkeys(label for c in configs for label in c.runs))
    head = ["Method", "Metric", *[c.title for c in configs], "Summary"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    csv_rows = []
    for label in labels:
        for k, metric in enumerate(TABLE2_METRICS):
            cells, means, stds = [], [], []  # stds: only configs with two or more seeds have one
            for c in configs:
                runs = exp.finished(c.runs.get(label, []))
                if metric == "VR" and not c.has_lights or not runs:
                    cells.append("–")
                    continue
                spec = get_spec(c.scenario)
                vals = [
                    float(exp.result(r)["TNC"])
                    if metric == "TNC"
                    else run_metrics(exp.records(r, "train"), spec.v_max)[metric]
                    for r in runs
                ]
                digits = 0 if metric == "TNC" else 2
                cells.append(cell(vals, digits))
                means.append(float(np.mean(vals)))
                std = float(np.std(vals, ddof=1)) if len(vals) > 1 else 0.0
                if len(vals) > 1:
                    stds.append(std)
                csv_rows.append([c.name, label, metric, means[-1], std, len(vals)])
            digits = 0 if metric == "TNC" else 2
            spread = f"({np.mean(stds):.{digits}f})" if stds else "(n=1)"
            summary = f"{np.mean(means):.{digits}f} {spread}" if means else "–"
            lines.append("| " + " | ".join([label if k == 0 else "", metric, *cells, summary]) + " |")
    return "\n".join(lines), csv_rows


def held_out_summaries(exp: Experiment, cfg: Config, split: str = "test") -> list[Summary]:
    out = []
    spec = get_spec(cfg.scenario)
    for label, runs in cfg.runs.items():
        done = exp.finished(runs)
        if done:
            out.append(summarize(label, cfg.title, {r.seed: exp.records(r, split) for r in done}, spec.v_max))
    return out


# -- statistics -------------------------------------------------------------------------------------------------
def hierarchical_ci(per_seed: list[np.ndarray], rng: np.random.Generator, level: float = 0.95) -> tuple[float, float]:
    """Percentile interval of the mean: resample seeds, then episodes within each chosen seed."""
    k = len(per_seed)
    means = np.empty(BOOTSTRAP)
    for b in range(BOOTSTRAP):
        picks = rng.integers(0, k, k)
        means[b] = np.mean([rng.choice(per_seed[i], len(per_seed[i])).mean() for i in picks])
    lo, hi = np.quantile(means, [(1 - level) / 2, (1 + level) / 2])
    return float(lo), float(hi)


def rate_ci(x: np.ndarray, n_boot: int, rng: np.random.Generator) -> tuple[float, float, float]:
    """mean(x) and its 95 % percentile bootstrap interval over episodes."""
    x = np.asarray(x, dtype=float)
    draws = [x[rng.integers(len(x), size=len(x))].mean() for _ in range(n_boot)]
    lo, hi = np.quantile(draws, [0.025, 0.975])
    return float(x.mean()), float(lo), float(hi)


def paired_difference(
    a: np.ndarray, b: np.ndarray, n_boot: int, rng: np.random.Generator
) -> tuple[float, float, float]:
    """mean(a - b) and its 95 % percentile bootstrap interval over paired episodes."""
    return rate_ci(np.asarray(a, dtype=float) - np.asarray(b, dtype=float), n_boot, rng)


def iqm(x: np.ndarray) -> float:
    """Interquartile mean (rliable): the mean of the middle 50% of the scores."""
    from scipy.stats import trim_mean

    return float(trim_mean(x, 0.25))


def stratified_ci(by_config: list[np.ndarray], stat, rng: np.random.Generator, level: float = 0.95):
    """rliable's stratified bootstrap: resample runs within each config, pool, apply `stat`."""
    draws = np.empty(BOOTSTRAP)
    for b in range(BOOTSTRAP):
        draws[b] = stat(np.concatenate([rng.choice(x, len(x)) for x in by_config]))
    lo, hi = np.quantile(draws, [(1 - level) / 2, (1 + level) / 2])
    return float(lo), float(hi)


def statistics(exp: Experiment) -> str:
    rng = np.random.default_rng(0)
    out = []
    for cfg in exp.configs.values():
        ref = exp.reference_label(cfg)
        rows = []
        per_label: dict[str, dict[str, list[float]]] = {}
        for label, runs in cfg.runs.items():
            done = exp.finished(runs)
            if not done:
                continue
            recs = [exp.records(r, "test") for r in done]
            cells = [label, str(len(done))]
            for metric, attr in (("SR", "success"), ("CR", "collision")):
                per_seed = [np.array([getattr(e, attr) for e in rs], float) for rs in recs]
                lo, hi = hierarchical_ci(per_seed, rng)
                cells.append(f"{np.mean([x.mean() for x in per_seed]):.2f} [{lo:.2f}, {hi:.2f}]")
            per_label[label] = {m: [exp.result(r)["test"][m] for r in done] for m in ("SR", "CR")}
            rows.append(cells)
        if not rows:
            continue
        head = ["Method", "seeds", "SR [95% CI]", "CR [95% CI]"]
        if ref in per_label:
            head += [f"SR: {ref} − method (t, p)", f"CR: {ref} − method (t, p)"]
            for cells in rows:
                if cells[0] == ref:
                    cells += ["", ""]
                    continue
                for m in ("SR", "CR"):
                    a, b = per_label[ref][m], per_label[cells[0]][m]
                    if len(a) < 2 or len(b) < 2:
                        cells.append(f"{np.mean(a) - np.mean(b):+.2f} (needs ≥2 seeds each)")
                    elif np.var(a) + np.var(b) == 0:
                        cells.append(f"{np.mean(a) - np.mean(b):+.2f} (no spread across seeds: t undefined)")
                    else:
                        with warnings.catch_warnings():  # scipy warns when the values nearly coincide
                            warnings.simplefilter("ignore", RuntimeWarning)
                            t, p = welch_t_test(a, b)
                        cells.append(f"{np.mean(a) - np.mean(b):+.2f} (t={t:.2f}, p={p:.3g})")
        out += [
            f"**{cfg.title}**",
            "",
            "| " + " | ".join(head) + " |",
            "|" + "---|" * len(head),
            *["| " + " | ".join(c) + " |" for c in rows],
            "",
        ]
    out += aggregate(exp, rng)
    return "\n".join(out)


def aggregate(exp: Experiment, rng: np.random.Generator) -> list[str]:
    """IQM and mean of the per-run test SR and CR over every (config, seed) run of each method."""
    labels = list(dict.fromkeys(label for c in exp.configs.values() for label in c.runs))
    rows = []
    for label in labels:
        cells = [label]
        for m in ("SR", "CR"):
            by_cfg = [
                np.array([exp.result(r)["test"][m] for r in exp.finished(c.runs.get(label, []))])
                for c in exp.configs.values()
            ]
            by_cfg = [x for x in by_cfg if len(x)]
            if not by_cfg:
                break
            pooled = np.concatenate(by_cfg)
            for stat in (iqm, np.mean):
                lo, hi = stratified_ci(by_cfg, stat, rng)
                cells.append(f"{stat(pooled):.2f} [{lo:.2f}, {hi:.2f}]")
        else:
            rows.append([*cells, str(len(by_cfg)), str(len(pooled))])
    if not rows:
        return []
    head = ["Method", "SR IQM [95% CI]", "SR mean [95% CI]", "CR IQM [95% CI]", "CR mean [95% CI]", "configs", "runs"]
    return [
        "**All configs** (each method over the configs it ran; a run's score is its test SR or CR)",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
        *["| " + " | ".join(r) + " |" for r in rows],
    ]


def model_selection(exp: Experiment) -> str:
    head = ["Config", "Method", "best seed", "validation SR", "validation CR", "test SR", "test CR", "checkpoint"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for cfg in exp.configs.values():
        for label, runs in cfg.runs.items():
            done = [r for r in exp.finished(runs) if r.learned]
            if not done:
                continue
            res = {r: exp.result(r) for r in done}
            best = max(
                done,
                key=lambda r: (res[r]["validation"]["SR"], -res[r]["validation"]["CR"], res[r]["validation"]["DS"]),
            )
            v, t = res[best]["validation"], res[best]["test"]
            lines.append(
                f"| {cfg.title} | {label} | {best.seed} | {v['SR']:.2f} | {v['CR']:.2f} | {t['SR']:.2f} | "
                f"{t['CR']:.2f} | {(best.rel_dir / FINAL_NAME).as_posix()} |"
            )
    return "\n".join(lines) if len(lines) > 2 else ""


def ablation_table(exp: Experiment, cfg: Config) -> str:
    labels = [label for label, runs in cfg.runs.items() if runs[0].variant]
    spec = get_spec(cfg.scenario)
    rows, ref = [], None
    for label in labels:
        done = exp.finished(cfg.runs[label])
        if not done:
            continue
        tails = []
        for r in done:
            recs = exp.records(r, "train")
            tails.append(run_metrics(recs[-tail_length(len(recs)) :], spec.v_max))
        sr, cr = [m["SR"] for m in tails], [m["CR"] for m in tails]
        ref = ref or (label, float(np.mean(cr)))
        rows.append(f"| {label} | {cell(sr)} | {cell(cr)} | {np.mean(cr) - ref[1]:+.3f} | {len(done)} |")
    if not rows:
        return ""
    assert ref is not None  # (set with the first row)
    n = max(r.episodes for runs in cfg.runs.values() for r in runs)
    head = f"| Variant | SR | CR | CR − {ref[0]} | seeds |\n|---|---|---|---|---|"
    return (
        f"**{cfg.title}**: training episodes {n - tail_length(n) + 1}–{n} (the last {int(ABLATION_TAIL * 100)}%, "
        f"at least one window of 10), mean (std) over seeds\n\n{head}\n" + "\n".join(rows)
    )


def tail_length(episodes: int) -> int:
    return min(episodes, max(10, int(episodes * ABLATION_TAIL)))


# -- figures --------------------------------------------------------------------------------------------------------
def curve(
    exp: Experiment, runs: list[RunSpec], key: str, smooth: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Episode, mean and std over seeds of progress.csv column `key` (each seed's moving average first)."""
    series = []
    for r in runs:
        path = exp.dir(r) / "progress.csv"
        if not path.is_file():
            continue
        pts = [(float(row["episode"]), float(row[key])) for row in read_progress(path) if row.get(key, "") != ""]
        if pts:
            ep, v = np.array(pts).T
            v = np.array([v[max(0, i - smooth + 1) : i + 1].mean() for i in range(len(v))])  # trailing mean
            series.append(dict(zip(ep, v)))
    if not series:
        return None
    episodes = np.array(sorted(set().union(*series)))
    vals = [[s[e] for s in series if e in s] for e in episodes]
    return episodes, np.array([np.mean(v) for v in vals]), np.array([np.std(v) for v in vals])


def thresholds(exp: Experiment, runs: list[RunSpec]) -> set[float]:
    """The f0 values in the runs' configs (GTR2L's risk-constraint threshold)."""
    out = set()
    for r in runs:
        path = exp.dir(r) / "config.json"
        if path.is_file():
            f0 = json.loads(path.read_text()).get("agent_config", {}).get("f0")
            if isinstance(f0, (int, float)):
                out.add(float(f0))
    return out


def smoothing_for(exp: Experiment, runs: list[RunSpec]) -> int:
    """Windows of 10 episodes averaged in the curves: about 1/20 of the longest run."""
    return max(1, round(max(r.episodes for r in runs) / 10 / 20))


def plot_curves(
    exp: Experiment,
    groups: dict[str, list[RunSpec]],
    keys: list[tuple[str, str]],
    title: str,
    path: Path,
    percent: bool = False,
) -> bool:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    all_runs = [r for rs in groups.values() for r in rs]
    smooth = smoothing_for(exp, all_runs)
    data = {k: {label: curve(exp, rs, k, smooth) for label, rs in groups.items()} for k, _ in keys}
    keys = [(k, name) for k, name in keys if any(v is not None for v in data[k].values())]
    if not keys:
        return False
    ncols = 3 if len(keys) > 4 else len(keys)
    nrows = -(-len(keys) // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.2 * ncols, 3.4 * nrows + 0.4), squeeze=False)
    for ax in axes.flat[len(keys) :]:
        ax.set_visible(False)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, (k, name) in zip(axes.flat, keys):
        for i, (label, c) in enumerate(data[k].items()):
            if c is None:
                continue
            ep, mean, std = c
            scale = 100.0 if percent and k in RATES else 1.0
            lo, hi = np.maximum(mean - std, 0.0), mean + std  # rates, λ and f are never negative
            hi = np.minimum(hi, 1.0) if k in RATES else hi
            ax.plot(ep, mean * scale, color=colors[i % len(colors)], label=label, marker="o" if len(ep) == 1 else None)
            ax.fill_between(ep, lo * scale, hi * scale, color=colors[i % len(colors)], alpha=0.2)
        if k == "f":  # the constraint's threshold: λ grows only while the mean f is above it
            for f0 in sorted(thresholds(exp, all_runs)):
                ax.axhline(f0, color="grey", ls="--", lw=1, label=f"f0 = {f0:g}")
            ax.legend(fontsize=8)
        ax.set_title(name)
        ax.set_xlabel("episode")
        if k in RATES:
            ax.set_ylim(-5 if percent else -0.05, 105 if percent else 1.05)
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=8)
    window = f"moving average of {smooth * 10} episodes" if smooth > 1 else "per 10-episode window"
    fig.suptitle(f"{title} — mean ± std over seeds, {window}")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return True


def plot_safety(summaries: list[Summary], title: str, path: Path) -> None:
    """The paper's Fig. 9 for one scenario: SR, mean speed and mean |acc| on test seeds, mean ± std over seeds."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6))
    names = [s.method for s in summaries]
    for ax, (k, label) in zip(
        axes, [("SR", "success rate"), ("speed", "mean speed (m/s)"), ("abs_acc", "mean |acc| (m/s²)")]
    ):
        ax.bar(
            names,
            [s.mean[k] for s in summaries],
            yerr=[s.std[k] for s in summaries],
            capsize=4,
            color=plt.rcParams["axes.prop_cycle"].by_key()["color"][: len(names)],
        )
        ax.set_title(label)
        ax.tick_params(axis="x", rotation=30)
        ax.grid(axis="y", alpha=0.3)
    axes[0].set_ylim(0, 1.05)
    fig.suptitle(
        f"{title} — held-out test seeds, mean ± std over seeds (over 10-episode windows / episodes with one seed)"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


# -- the report -------------------------------------------------------------------------------------------------------
def write_report(root: Path) -> Path:
    """Write root/report/ (report.md, CSVs, PNGs); returns the path of report.md."""
    exp = Experiment(root)
    out = exp.root / "report"
    out.mkdir(exist_ok=True)
    runs = exp.grid.runs
    finished = exp.finished(runs)
    lines = [
        f"# Experiment {exp.grid.name}",
        "",
        f"Grid: `{GRID_COPY}` (a copy of the file given to `main.py experiment`). {len(finished)} of "
        f"{len(runs)} runs finished; only those enter the tables. Generated by `python main.py report "
        f"{exp.root}`.",
        "",
    ]
    unfinished = [r for r in runs if r not in finished]
    if unfinished:
        lines += ["Not finished (training episodes logged / budget; see each run.log and status.csv):", ""]
        lines += [f"- {r.rel_dir.as_posix()}: {episodes_done(exp.dir(r))}/{r.episodes}" for r in unfinished] + [""]
    r0 = runs[0]
    lines += [
        "Episode seeds of run seed n: training n·100,000 + i; validation 20,000,000 + 1000·n + i "
        f"({r0.validation_episodes} per run); test 10,000,000 + 1000·n + i ({r0.test_episodes} per run). "
        "Rule-based methods drive the training episodes without learning.",
        "",
    ]

    md2, rows2 = table2(exp)
    lines += [
        "## Table II — training",
        "",
        "Over all training episodes of a run (rates per 10-episode window, averaged); TNC = collisions during "
        "training; mean (std) over seeds; Summary = mean over the configs a method ran of the means (and of the "
        "stds of its configs with two or more seeds; n=1 where it has none). VR – where the scenario has no "
        "traffic lights.",
        "",
        md2,
        "",
    ]
    with (out / "table2.csv").open("w", newline="") as fh:
        csv.writer(fh).writerows([["config", "method", "metric", "mean", "std", "seeds"], *rows2])

    summaries = []
    lines += ["## Table III — held-out test seeds", ""]
    for cfg in exp.configs.values():
        s = held_out_summaries(exp, cfg)
        if s:
            summaries += s
            lines += [f"**{cfg.title}**", "", markdown_table(s), ""]
            if get_spec(cfg.scenario).paper_index >= 5:  # the safety-critical scenarios: Fig. 9's bars
                plot_safety(s, cfg.title, out / f"safety-{cfg.name}.png")
                lines += [f"![{cfg.title}](safety-{cfg.name}.png)", ""]
    write_csv(out / "table3.csv", summaries)

    lines += [
        "## Statistics (test seeds)",
        "",
        "Intervals: 95% percentile bootstrap, "
        f"{BOOTSTRAP} resamples; per config hierarchical (seeds, then episodes within a seed). Tests: Welch's "
        "t-test (scipy.stats.ttest_ind, equal_var=False) over the per-seed test values of GTR2L and each other "
        "method; with 2-3 seeds per method they detect only large differences. Across configs: IQM "
        "(interquartile mean) and mean of the per-run scores with rliable's stratified bootstrap (runs "
        "resampled within each config).",
        "",
        statistics(exp),
        "",
    ]
    sel = model_selection(exp)
    if sel:
        lines += [
            "## Model selection",
            "",
            "Per learned method, the seed with the best validation SR (then lower CR, "
            "higher DS), reported on its test seeds.",
            "",
            sel,
            "",
        ]

    lines += ["## Training curves (Fig. 6)", ""]
    for cfg in exp.configs.values():
        png = out / f"curves-{cfg.name}.png"
        keys = [
            ("SR", "success rate"),
            ("CR", "collision rate"),
            ("VR", "violation rate"),
            ("lambda", "λ (dual)"),
            ("f", "mean f of the actor's states"),
        ]
        if plot_curves(exp, cfg.runs, keys, cfg.title, png):
            lines += [f"![{cfg.title}]({png.name})", ""]
    for cfg in exp.configs.values():
        variants = {label: rs for label, rs in cfg.runs.items() if rs[0].variant}
        if not variants:
            continue
        png = out / f"ablation-{cfg.name}.png"
        lines += ["## Ablation (Fig. 10)", "", ablation_table(exp, cfg), ""]
        if plot_curves(
            exp,
            variants,
            [("SR", "success rate (%)"), ("CR", "collision rate (%)"), ("lambda", "λ"), ("f", "mean f")],
            f"ablation, {cfg.title}",
            png,
            percent=True,
        ):
            lines += [f"![ablation {cfg.title}]({png.name})", ""]
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "experiment_dir", type=Path, help="a folder written by `main.py experiment`, e.g. runs/experiments/smoke"
    )


def run(args: argparse.Namespace) -> int:
    path = write_report(args.experiment_dir)
    print(f"wrote {path} (tables, statistics) and its figures in {path.parent}")
    return 0
