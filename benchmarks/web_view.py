"""Per-frame cost of the browser view: stable handles updated in place vs re-creating every moving node.

    .venv/bin/python benchmarks/web_view.py [--frames 200] [--users 25] [--rounds 5]

Both variants run the same `WebView.draw` (camera, lights, panel text, f plot) on the same frames; they differ
only in how road users and the ego reach the scene: `in place` is app/web.py (one box per road user, position /
orientation / colour assigned when they change), `re-create` removes and adds every road-user and ego box each
frame. The road users drive on circles so every position and heading changes every frame, and a third of them
change colour (risk share) each decision step: the in-place variant's worst case. Each variant runs with no
browser connected and with one connected client (a bare websocket client reading everything the server sends,
as the page does); the two variants run back to back in each of `--rounds` rounds and each round's ratio
compares them under the same machine load. "scene-update calls" counts the messages the view queues for
the clients per frame. Targets (issue 7): in place >= 5x cheaper than re-creation and <= 5 ms per frame.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import msgspec  # noqa: E402
import numpy as np  # noqa: E402
import viser  # noqa: E402
from websockets.sync.client import connect  # noqa: E402

from app.risk_monitor import Risk  # noqa: E402
from app.web import WebView  # noqa: E402
from gtr2l.scenarios.frame import EgoState, Frame, Lane, RoadMap, RoadUser  # noqa: E402


class RecreatingWebView(WebView):
    """The naive alternative: every road user and the ego are new boxes every frame."""

    def _draw_ego(self, frame, pose) -> None:
        if self._ego is not None:
            self._ego.remove()
        self._ego = None
        super()._draw_ego(frame, pose)

    def _draw_actors(self, actors, shares) -> None:
        for handle in self._actors.values():
            handle.remove()
        self._actors, self._actor_sent = {}, {}
        super()._draw_actors(actors, shares)


def frames(n_frames: int, n_users: int) -> list[tuple[Frame, Risk]]:
    """Road users on concentric circles (every pose changes every step); risk shares change every 5 steps."""
    out, risk = [], None
    for k in range(n_frames):
        t = 0.1 * k
        users = []
        for i in range(n_users):
            r, w = 20.0 + 4.0 * i, 0.3 + 0.01 * i
            a = w * t + i
            kind = "pedestrian" if i % 5 == 4 else "vehicle"
            size = (0.5, 0.5) if kind == "pedestrian" else (4.5, 1.8)
            users.append(RoadUser(f"u{i}", kind, r * math.cos(a), r * math.sin(a), r * w, a + math.pi / 2, *size))
        ego = EgoState(
            x=10.0 * math.cos(0.2 * t), y=10.0 * math.sin(0.2 * t), speed=2.0, accel=0.0, heading=0.2 * t + math.pi / 2
        )
        decision = k // 5
        if k % 5 == 0:  # a new Risk each decision step (0.5 s), as the RiskMonitor delivers them
            shares = {f"u{i}": ((i + decision) % 7) / 7.0 for i in range(0, n_users, 3)}
            risk = Risk(
                time=0.5 * decision,
                f=0.3,
                cost=0.2,
                sigma=0.4,
                aleatoric=0.3,
                epistemic=0.1,
                m_star=3,
                barrier=0.1,
                path=[(ego.x + j, ego.y) for j in range(8)],
                path_sigma=[0.1 * j for j in range(8)],
                actor_risk=shares,
            )
        out.append((Frame(time=t, step=k, ego=ego, actors=tuple(users)), risk))
    return out


def road_map() -> RoadMap:
    rings = tuple(
        Lane(f"ring{i}", tuple((r * math.cos(a), r * math.sin(a)) for a in np.linspace(0, 2 * math.pi, 64)), 3.5)
        for i, r in enumerate(range(20, 130, 20))
    )
    return RoadMap("rings", lanes=rings, bounds=(-130.0, -130.0, 130.0, 130.0))


class DrainingClient:
    """One connected page: a websocket that reports a camera and then reads everything the server sends."""

    def __init__(self, port: int):
        self.ws = connect(f"ws://127.0.0.1:{port}", subprotocols=[f"viser-v{viser.__version__}"], max_size=None)
        self.ws.send(
            msgspec.msgpack.encode(
                {
                    "type": "ViewerCameraMessage",
                    "wxyz": [1.0, 0.0, 0.0, 0.0],
                    "position": [0.0, -30.0, 30.0],
                    "fov": 1.0,
                    "near": 0.5,
                    "far": 5000.0,
                    "image_height": 720,
                    "image_width": 1280,
                    "look_at": [0.0, 0.0, 0.0],
                    "up_direction": [0.0, 0.0, 1.0],
                }
            )
        )
        self._stop = False
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        while not self._stop:
            try:
                self.ws.recv(timeout=0.2)
            except TimeoutError:
                continue
            except Exception:
                return

    def close(self) -> None:
        self._stop = True
        self.ws.close()
        self._thread.join(timeout=5)


def measure(view_cls, data, hud, with_client: bool) -> dict:
    view = view_cls(port=0, max_fps=1e9)
    sent = [0]
    iface = view.server.scene._websock_interface
    queue_message = iface.queue_message

    def counting(message):
        sent[0] += 1
        return queue_message(message)

    iface.queue_message = counting
    client = None
    try:
        view.set_map(road_map())
        if with_client:
            client = DrainingClient(view.port)
            deadline = time.monotonic() + 10
            while not view.server.get_clients() and time.monotonic() < deadline:
                time.sleep(0.01)
        view.draw(data[0][0], data[0][0], 1.0, data[0][1], hud)  # first appearance: creation is not measured
        times, counts = [], []
        for i, ((prev, _), (frame, risk)) in enumerate(zip(data, data[1:])):
            # the panel (HUD text, f plot) refreshes on every 6th frame (5 Hz at 30 fps) in both variants,
            # instead of on the wall clock, which would give the slower variant more panel refreshes
            view._last_text = view._last_plot = -math.inf if i % 6 == 0 else math.inf
            sent[0] = 0
            t0 = time.perf_counter()
            view.draw(prev, frame, 1.0, risk, hud)
            times.append(time.perf_counter() - t0)
            counts.append(sent[0])
        if client is not None:
            time.sleep(0.3)  # let the server finish sending before the connection closes
    finally:
        if client is not None:
            client.close()
        view.close()
    return {"ms": [1e3 * t for t in times], "msgs": counts}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--users", type=int, default=25)
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args(argv)
    data = frames(args.frames, args.users)
    hud = {"scenario": "rings", "time": 0.0, "risk_history": [(0.5 * k, 0.3) for k in range(60)]}
    variants = (("in place", WebView), ("re-create", RecreatingWebView))
    # per (variant, client): the median ms of each round, and every frame's message count; the two variants of
    # a round run back to back, so each round's ratio compares them under the same machine load
    medians: dict[tuple[str, bool], list[float]] = {}
    msgs: dict[tuple[str, bool], list[int]] = {}
    for _ in range(args.rounds):
        for with_client in (False, True):
            for name, cls in variants:
                r = measure(cls, data, hud, with_client)
                medians.setdefault((name, with_client), []).append(statistics.median(r["ms"]))
                msgs.setdefault((name, with_client), []).extend(r["msgs"])
    print(f"\n{args.users} road users + ego, {args.frames - 1} frames per variant and round, {args.rounds} rounds\n")
    print(
        "| client | variant | scene-update calls / frame | ms / frame (median of rounds) | ms / frame (worst round) "
        "| re-create / in place (median of the rounds' ratios) |"
    )
    print("|---|---|---:|---:|---:|---:|")
    verdict = []
    for with_client in (False, True):
        ratios = [re / ip for re, ip in zip(medians[("re-create", with_client)], medians[("in place", with_client)])]
        for name, _ in variants:
            m = medians[(name, with_client)]
            ratio = f"{statistics.median(ratios):.1f}x" if name == "re-create" else "1.0x"
            print(
                f"| {'1 page' if with_client else 'none'} | {name} | {statistics.mean(msgs[(name, with_client)]):.1f} "
                f"| {statistics.median(m):.2f} | {max(m):.2f} | {ratio} |"
            )
        verdict.append(
            (with_client, statistics.median(ratios), min(ratios), statistics.median(medians[("in place", with_client)]))
        )
    print()
    for with_client, ratio, worst, base in verdict:
        ok = ratio >= 5.0 and base <= 5.0
        print(
            f"{'with one page' if with_client else 'no page'}: in place {base:.2f} ms/frame, re-creation {ratio:.1f}x "
            f"slower (lowest round {worst:.1f}x) -> targets (>= 5x, <= 5 ms) {'met' if ok else 'NOT met'}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
