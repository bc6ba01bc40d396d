"""sha256 per recorded SUMO episode: the check that a refactor of the SUMO backend changes no output.

Every SUMO scenario, each of its flows, a few seeds, driven through DrivingEnv by fixed policies (the IDM
baseline, and seeded random actions with lane changes where the scenario has them), plus S1 under
collision="paper"; and backend-level episodes (SumoBackend.step with mixed observe flags and advance() with
random controls and lane changes). Each episode's hash covers every observation (bytes), reward, info
(events, flags, the Frame's repr) and every Frame the backend returned. Run it before and after a change, on the
same layouts, and compare:

    python benchmarks/backend_identity.py --out before.json
    python benchmarks/backend_identity.py --out after.json --compare before.json

PYTHONPATH picks the tree it runs (e.g. a `git worktree` of the commit before the change).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys

import numpy as np

from gtr2l.agents.idm import IDMDriver
from gtr2l.scenarios.frame import Control
from gtr2l.scenarios.registry import get_spec, make_env
from gtr2l.scenarios.sumo.backend import SumoBackend

SCENARIOS = ("left-turn", "crossing", "two-signals", "composite", "ped-left-turn")
DECISIONS = 60  # decision steps (0.5 s) per environment episode at most


def env_episodes(name: str, flow: str, seeds, options: dict, decisions: int) -> dict[str, str]:
    """{key: sha256} of DrivingEnv episodes under the IDM driver and under seeded random actions."""
    spec = get_spec(name)
    env = make_env(name, flow=flow, **options)
    out = {}
    try:
        for policy in ("idm", "random"):
            for seed in seeds:
                h = hashlib.sha256()
                obs, info = env.reset(seed=seed)
                h.update(obs.tobytes())
                h.update(repr(info).encode())
                driver, rng = IDMDriver(spec), np.random.default_rng([seed, 17])
                for _ in range(decisions):
                    if policy == "idm":
                        action = driver.act(info["frame"])
                    else:
                        action = rng.uniform(-1.0, 1.0, env.action_space.shape).astype(np.float32)
                    obs, reward, term, trunc, info = env.step(action)
                    h.update(obs.tobytes())
                    h.update(repr((reward, term, trunc, info)).encode())
                    if term or trunc:
                        break
                tag = ",".join(f"{k}={v}" for k, v in options.items())
                out[f"env {name} flow={flow} {policy} seed={seed} {tag}".strip()] = h.hexdigest()
    finally:
        env.close()
    return out


def backend_episodes(name: str, flow: str, seeds, steps: int) -> dict[str, str]:
    """{key: sha256} of SumoBackend episodes: single steps (observed every third) then advance() calls of
    1-9 steps, random accelerations and lane changes, every Frame and event hashed."""
    b = SumoBackend(name, flow=flow)
    out = {}
    try:
        for seed in seeds:
            h = hashlib.sha256()
            rng = np.random.default_rng([seed, 71])
            h.update(repr(b.reset(seed)).encode())
            n = 0
            while n < steps:
                control = Control(float(rng.uniform(-4.0, 3.0)), int(rng.integers(-1, 2)) if rng.random() < 0.1 else 0)
                if n < steps // 3:
                    frame = b.step(control, observe=n % 3 == 0)
                    h.update(repr(frame).encode())
                    n += 1
                    events = frame.events
                else:
                    k = int(rng.integers(1, 10))
                    frame, events = b.advance(control, k, observe=bool(rng.random() < 0.8))
                    h.update(repr((frame, events)).encode())
                    n += k
                if frame.collided or frame.reached_goal:
                    break
            out[f"backend {name} flow={flow} seed={seed}"] = h.hexdigest()
        out[f"road_map {name}"] = hashlib.sha256(repr(b.road_map()).encode()).hexdigest()
    finally:
        b.close()
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, help="write {episode: sha256} here (JSON)")
    parser.add_argument("--compare", help="a JSON file of an earlier run: report equal / different / missing")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--scenarios", nargs="+", default=list(SCENARIOS))
    args = parser.parse_args()
    seeds = range(args.seeds)
    hashes: dict[str, str] = {}
    for name in args.scenarios:
        for flow in get_spec(name).flows:
            hashes.update(env_episodes(name, flow, seeds, {}, DECISIONS))
            print(f"{name} flow {flow}: env done", file=sys.stderr, flush=True)
        hashes.update(backend_episodes(name, get_spec(name).flows[0], seeds, 300))
        print(f"{name}: backend done", file=sys.stderr, flush=True)
    if "left-turn" in args.scenarios:
        hashes.update(env_episodes("left-turn", "2", seeds, {"collision": "paper"}, DECISIONS))
    with open(args.out, "w") as f:
        json.dump(hashes, f, indent=1, sort_keys=True)
    print(f"{len(hashes)} episode hashes written to {args.out}")
    if args.compare:
        with open(args.compare) as f:
            before = json.load(f)
        equal = sorted(k for k in hashes if before.get(k) == hashes[k])
        different = sorted(k for k in hashes if k in before and before[k] != hashes[k])
        missing = sorted(set(before) ^ set(hashes))
        print(f"equal {len(equal)}, different {len(different)}, in one run only {len(missing)}")
        for k in different + missing:
            print(("DIFFERENT " if k in different else "ONE SIDE ") + k)
        sys.exit(1 if different or missing else 0)


if __name__ == "__main__":
    main()
