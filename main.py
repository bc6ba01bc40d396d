"""GTR2L Driving Lab command line: one command, several sub-commands; no logic of its own.

    python main.py                      the app: a trained GTR2L agent drives scenario 1 with live risk
    python main.py <command> --help     help on one command

Exit status: 0 done; 2 bad input (one line naming the fix); 1 a simulator crash (its cause printed); 130 Ctrl+C.
"""

from __future__ import annotations

import importlib
import os
import sys

os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")  # keep pygame's banner out of CLI output

# name -> (module with add_arguments(parser) and run(args) -> int, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "app": ("app.cli", "run the app (default): agent or human driving with the live risk overlay"),
    "evaluate": ("gtr2l.training.evaluate", "evaluate a method on a scenario and print the metrics table"),
    "train": ("gtr2l.training.train", "train an agent: GTR2L or a baseline (`main.py train --help` lists the methods)"),
    "experiment": (
        "gtr2l.training.experiment",
        "run a grid of trainings (methods x scenarios x seeds) on Ray, resumable",
    ),
    "report": ("gtr2l.training.report", "the paper's tables, curves and statistics of an experiment folder"),
    "pretrained": (
        "gtr2l.training.pretrained",
        "ship a training run's agent as gtr2l/pretrained/<scenario>.pt, evaluated beside baselines",
    ),
    "replay": ("app.replay", "replay a recorded MCAP session"),
    "web": ("app.web_session", "run a live session in the browser view (viser)"),
    "calibrate-wheel": ("drivers.calibrate", "write a calibration file for a USB steering wheel"),
    "draw-map": ("gtr2l.scenarios.plot", "draw a scenario's road network with traffic to a PNG"),
    "scenarios": ("gtr2l.scenarios.listing", "list the scenarios and their options"),
    "risk-quality": (
        "gtr2l.training.risk_quality",
        "score a GTR2L world model's risk as a warning (AUROC, AP, lead, false alarms) and calibrate it",
    ),
    "trial": ("app.trials", "human-driver trials: `trial run PROTOCOL --participant P`, `trial report PROTOCOL`"),
    "recordings": ("app.recordings_index", "the recordings library: list / filter / export recorded sessions"),
}


def _usage() -> str:
    width = max(map(len, COMMANDS))
    lines = [__doc__.strip(), "", "commands:"]
    lines += [f"  {name:<{width}}  {help_}" for name, (_, help_) in COMMANDS.items()]
    lines += ["", "With no command, `app` runs (its options, e.g. --headless --seconds N, may be given directly)."]
    return "\n".join(lines)


def typo_distance(a: str, b: str) -> float:
    """Edit distance from `a` to `b` in which swapping two neighbouring letters, the commonest slip, costs half."""
    d = [[float(i + j) if i * j == 0 else 0.0 for j in range(len(b) + 1)] for i in range(len(a) + 1)]
    for i in range(1, len(a) + 1):
        for j in range(1, len(b) + 1):
            d[i][j] = min(d[i - 1][j] + 1, d[i][j - 1] + 1, d[i - 1][j - 1] + (a[i - 1] != b[j - 1]))
            if i > 1 and j > 1 and a[i - 1] == b[j - 2] and a[i - 2] == b[j - 1]:
                d[i][j] = min(d[i][j], d[i - 2][j - 2] + 0.5)
    return d[-1][-1]


def unknown_command(word: str) -> str:
    """The message for a first word that is neither a command nor an option of the default `app` command."""
    best = min(COMMANDS, key=lambda name: typo_distance(word, name))
    if typo_distance(word, best) <= max(1, len(word) // 3):
        return f"unknown command '{word}' — did you mean '{best}'?"
    return f"unknown command '{word}'; choose one of: {', '.join(COMMANDS)} (`main.py --help` says what each does)"


def main(argv: list[str] | None = None) -> int:
    import argparse

    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] in ("-h", "--help"):
        print(_usage())
        return 0
    if argv and argv[0] not in COMMANDS and not argv[0].startswith("-"):
        print(f"error: {unknown_command(argv[0])}", file=sys.stderr)  # the app takes options only, no words
        return 2
    name = argv.pop(0) if argv and argv[0] in COMMANDS else "app"
    module = importlib.import_module(COMMANDS[name][0])
    parser = argparse.ArgumentParser(prog=f"main.py {name}", description=COMMANDS[name][1])
    module.add_arguments(parser)
    args = parser.parse_args(argv)
    from gtr2l.errors import UserError

    try:
        return int(module.run(args) or 0)
    except UserError as err:
        crashed = isinstance(err, RuntimeError)  # failed while running (SumoCrashError), not bad input
        if crashed:
            import traceback

            traceback.print_exception(err, file=sys.stderr)  # the simulator's own error and where it happened
        print(f"error: {err}", file=sys.stderr)
        return 1 if crashed else 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
