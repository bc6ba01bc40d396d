"""Risk quality of a GTR2L checkpoint as a warning, next to the inverse-TTC baseline (issue 14).

The same program as `main.py risk-quality` (gtr2l/training/risk_quality.py, where the method and the seeds are
documented); this file only makes it runnable from benchmarks/ like the other measurements:

    .venv/bin/python benchmarks/risk_quality.py --checkpoint gtr2l/pretrained/highway.pt \\
        --drivers idm agent reckless --val-episodes 15 --episodes 30 --out runs/risk-quality/s6
    .venv/bin/python benchmarks/risk_quality.py --checkpoint CALIBRATED.pt --drivers --shield-episodes 100

Results and the commands that made them: benchmarks/results/risk_quality.md.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from main import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main(["risk-quality", *sys.argv[1:]]))
