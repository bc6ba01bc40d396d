"""Live world-model risk for the app: the probability of a violation along the predicted path (calibrated),
its alarm and lead, f, ĉ, σ̂ (aleatoric / epistemic), m*, b, the predicted ego path, each road user's share of
the risk and the kinematic TTC beside it, computed off the render thread (paper §III-B/C, DESIGN.md §5, §7).

`RiskMonitor.compute` scores one decision step synchronously (headless runs and the benchmark use it);
`submit` hands the newest (frame, obs, action) to a worker thread and returns at once, and `latest` returns the
newest finished `Risk`. The worker keeps only the newest submission ("latest wins"), so a slow model skips
decision steps rather than falling behind or blocking the frame.

What is shown (issue 14):
- The predicted path holds the driver's action for m* decision steps (the "if I keep doing this" path:
  `WorldModel.lookahead`, mixture mean, no barrier margin, the same rollout the shield and the benchmark score),
  or, when the checkpoint's calibration was fitted on a warning reading, for its fixed `warning_steps`, with the
  agent's policy after the first step where `warning_rollout = "policy"` (GTR2LAgent.warning_lookahead). `p_path` = 1 − Π(1 − ĉ_t) over its
  steps; `p_collision` is that through the checkpoint's `RiskCalibration` (P(collision within horizon_s)), or
  the raw value with `calibrated` False. `alarm` compares it with the calibration's threshold (set for a
  target false-alarm rate on validation episodes; 0.5 without a calibration). `lead_s` is when the path first
  reaches the alarm level ((step + 1)·Δt), None when it does not.
- `f` is the paper's f(s^m, a^m) at the end of that path (Eq. 12); `cost`, `sigma`, `aleatoric`, `epistemic`
  are of its first step.
- `ttc_s` is the kinematic time-to-collision from the Frame (gtr2l.scenarios.ttc) and `ttc_alarm` its alarm at
  the calibration's TTC threshold: where it warns and the model does not, the views show both, labelled.
- Predicted ego path points: the predicted v_ego and θ_ego (features 24, 25, scales from ObservationLayout) are
  integrated from the ego's current pose. Uncertainty per point (metres) from the predicted per-feature variance
  (aleatoric + epistemic) of v_ego and θ_ego: the longitudinal spread Δt·σ_v accumulates step by step and the
  lateral spread is s·σ_θ (s = distance travelled), added in quadrature, treating the steps as independent.
- actor_risk (occlusion): each road user that fills an observation sector is removed from the state (its sector
  set to the "far and still" value) and f re-scored one step ahead; its contribution is max(0, f − f_without).
  All rows share the first batched model call; only the action and the shadow action roll on for the rest
  of the path.
- Shadow suggestion: the agent's deterministic action with the same path probability; when that exceeds the
  agent's shield threshold, the shielded action (and its risk) as the agent would drive it.
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gtr2l.scenarios.frame import Frame
from gtr2l.scenarios.observation import EMPTY_SECTOR, FEATURES_PER_USER, ObservationLayout, sector_users
from gtr2l.scenarios.spec import ScenarioSpec
from gtr2l.scenarios.ttc import inverse_ttc

PATH_SUBSTEPS = 4  # points drawn per decision step of the predicted path


@dataclass
class Risk:
    """The world model's view of one decision step, as drawn by the views and written by the recorder."""

    time: float  # simulation time of the frame scored
    f: float  # potential risk f = β ĉ + (1 - β) σ̂, in [0, 1]
    cost: float  # ĉ, predicted collision / violation probability
    sigma: float  # σ̂, total (normalised) uncertainty
    aleatoric: float
    epistemic: float
    m_star: int  # adaptive prediction horizon (decision steps)
    barrier: float  # b from the barrier policy
    shadow_action: list[float] | None = None  # the agent's suggestion while a human drives
    shadow_f: float | None = None  # f of that suggestion
    path: list[tuple[float, float]] = field(default_factory=list)  # predicted ego path (map frame)
    path_sigma: list[float] = field(default_factory=list)  # its uncertainty (metres) per point
    actor_risk: dict[str, float] = field(default_factory=dict)  # road-user id -> contribution in [0, 1]
    action: list[float] | None = None  # the action that was scored (the driver's)
    latency_ms: float = 0.0  # wall time the model took for this step
    p_path: float | None = None  # raw 1 − Π(1 − ĉ_t) along the predicted path (None: a recording made before it)
    p_collision: float | None = None  # what the overlay shows: p_path calibrated (= p_path when not calibrated)
    calibrated: bool = False
    horizon_s: float | None = None  # a calibrated p_collision is P(collision within this many seconds)
    alarm: bool = False  # p_collision above the alarm threshold
    alarm_threshold: float = 0.5
    lead_s: float | None = None  # seconds until the predicted path reaches the alarm level
    ttc_s: float | None = None  # kinematic time-to-collision from the Frame (None: nobody on a collision course)
    ttc_alarm: bool = False  # the TTC channel's own alarm

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["path"] = [list(p) for p in self.path]
        return d

    @staticmethod
    def from_dict(d: dict[str, Any]) -> "Risk":
        names = {f.name for f in dataclasses.fields(Risk)}
        kw = {k: v for k, v in d.items() if k in names}
        kw["path"] = [(float(x), float(y)) for x, y in kw.get("path", ())]
        kw["m_star"] = int(kw.get("m_star", 0))
        return Risk(**kw)

    @property
    def ttc_only(self) -> bool:
        """The kinematic channel warns and the model does not: the gap the overlay must not hide."""
        return self.ttc_alarm and not self.alarm


def _floats(x) -> np.ndarray:
    """A model output (tensor, array or number) as a 1-D float64 numpy array."""
    if hasattr(x, "detach"):
        x = x.detach().cpu().numpy()
    return np.asarray(x, dtype=np.float64).reshape(-1)


class RiskMonitor:
    """Scores the driver's (and the shadow agent's) action with a GTR2L agent's world model and barrier."""

    def __init__(self, checkpoint_path: str | Path | None, spec: ScenarioSpec, *, agent: Any = None, fast: bool = True):
        """Load the agent from `checkpoint_path` (or use `agent`, already loaded); it must carry a world model.

        `fast`: roll the paths out with the numpy copy of the lookahead (gtr2l.models.lookahead_fast, a snapshot
        of the weights taken here; tests compare it with the plain path); False uses WorldModel.lookahead itself.
        """
        if agent is None:
            from gtr2l.agents import load_agent

            assert checkpoint_path is not None, "a checkpoint path, or an agent already loaded"
            agent = load_agent(Path(checkpoint_path), spec)
        if getattr(agent, "world_model", None) is None:
            from gtr2l.errors import UserError

            raise UserError(
                f"{checkpoint_path}: this checkpoint has no world model; the risk overlay needs a GTR2L checkpoint"
            )
        self.agent = agent
        self.model = agent.world_model
        self.spec = spec
        self.layout = ObservationLayout.for_spec(spec)
        self.checkpoint_path = None if checkpoint_path is None else Path(checkpoint_path)
        from gtr2l.models import WorldModel
        from gtr2l.models.lookahead_fast import FastLookahead

        self.fast = bool(fast) and isinstance(self.model, WorldModel)  # a stand-in model keeps its own lookahead
        self._lookahead = FastLookahead(self.model) if self.fast else self.model.lookahead
        self._cond = threading.Condition()
        self._pending: tuple | None = None
        self._latest: Risk | None = None
        self._busy = False
        self._generation = 0  # bumped by clear(): results of an earlier episode are dropped
        self._closed = False
        self._error: BaseException | None = None
        self._thread: threading.Thread | None = None

    # -- asynchronous use (the app) -----------------------------------------------------------------------
    def submit(self, frame: Frame, obs: np.ndarray, action: np.ndarray, shadow: bool = False) -> None:
        """Queue this decision step for scoring and return at once; an unscored older submission is dropped."""
        with self._cond:
            if self._thread is None:
                self._thread = threading.Thread(target=self._work, name="risk-monitor", daemon=True)
                self._thread.start()
            job = (frame, np.array(obs, dtype=np.float32), np.array(action, dtype=np.float32), shadow)
            self._pending = (self._generation, job)
            self._cond.notify()

    def latest(self) -> Risk | None:
        """The newest finished Risk (None before the first); re-raises a failure of the worker."""
        if self._error is not None:
            err, self._error = self._error, None
            raise err
        return self._latest

    def idle(self) -> bool:
        """True when nothing is queued or being scored."""
        with self._cond:
            return self._pending is None and not self._busy

    def wait_idle(self, timeout: float = 5.0) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.idle():
                return True
            time.sleep(0.001)
        return self.idle()

    def clear(self) -> None:
        """Forget the latest result (a new episode starts)."""
        with self._cond:
            self._pending = None
            self._latest = None
            self._generation += 1

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify()
        if self._thread is not None:
            self._thread.join(timeout=2.0)

    def _work(self) -> None:
        import torch

        torch.set_num_threads(1)  # the render thread keeps the other core
        while True:
            with self._cond:
                while self._pending is None and not self._closed:
                    self._cond.wait()
                if self._closed:
                    return
                assert self._pending is not None  # (not closed: a job is pending)
                (generation, job), self._pending = self._pending, None
                self._busy = True
            try:
                risk = self.compute(*job)
                with self._cond:
                    if generation == self._generation:
                        self._latest = risk
            except BaseException as err:  # surfaced on the render thread by latest()
                self._error = err
            finally:
                with self._cond:
                    self._busy = False

    # -- synchronous scoring --------------------------------------------------------------------------------
    def compute(self, frame: Frame, obs: np.ndarray, action: np.ndarray, shadow: bool = False) -> Risk:
        """Score `action` in `frame` (and, with `shadow`, the agent's own suggestion) for one decision step.

        The action, the suggestion and the six occlusions roll out m* steps together, one batched prediction
        per step; row 0 is the predicted path.
        """
        import torch

        start = time.perf_counter()
        obs = np.asarray(obs, dtype=np.float32).reshape(-1)
        action = np.clip(np.asarray(action, dtype=np.float32).reshape(-1), -1.0, 1.0)
        with torch.inference_mode():
            sectors = sector_users(frame, self.spec.sector_choice, self.spec.sector_band)
            occupied = [k for k, hit in enumerate(sectors) if hit is not None]
            rows_obs, rows_act = [obs], [action]
            suggestion = None
            if shadow:
                suggestion = np.clip(_floats(self.agent.act(obs, deterministic=True)).astype(np.float32), -1.0, 1.0)
                rows_obs.append(obs)
                rows_act.append(suggestion)
            first_occ = len(rows_obs)
            for k in occupied:
                o = obs.copy()
                o[FEATURES_PER_USER * k : FEATURES_PER_USER * (k + 1)] = EMPTY_SECTOR
                rows_obs.append(o)
                rows_act.append(action)
            # the driver's (and the shadow's) path rolls out; the occlusions are scored one step ahead only (each
            # row rolled out would multiply the per-decision cost, measured: benchmarks/results/app_frame.md)
            la = self._warning_path(np.stack(rows_obs), np.stack(rows_act), shared_horizon=True, roll_rows=first_occ)
            first_f = _floats(la.first_risk)  # f(s, a) of every row, the occlusions' from the same first call
            m_star = int(_floats(la.m_star)[0])
            cumulative = _array(la.cumulative())  # [M, rows] raw, non-decreasing along each path
            shown = self._calibrated(cumulative)
            p = shown[np.minimum(_floats(la.m_star).astype(int), len(shown)) - 1, np.arange(shown.shape[1])]
            path, path_sigma = self._path(frame, _array(la.next_obs)[:m_star, 0], _array(la.var_obs)[:m_star, 0])
            shadow_f = None if suggestion is None else float(p[1])
            if shadow_f is not None and shadow_f > self._shield_threshold():  # (shadow_f: None without suggestion)
                suggestion, info = self._shielded_act(obs)  # the agent's shield would replace its action
                suggestion = np.clip(_floats(suggestion).astype(np.float32), -1.0, 1.0)
                shadow_f = float(info.get("f_after", shadow_f)) if isinstance(info, dict) else shadow_f
            barrier = self._barrier(obs)
        threshold = self._alarm_threshold()
        crossed = np.nonzero(shown[:m_star, 0] > threshold)[0]
        inv_ttc = inverse_ttc(frame)
        ttc_thr = self._ttc_threshold()
        actor_risk = {}
        for j, k in enumerate(occupied):
            hit = sectors[k]
            assert hit is not None  # (an occupied sector)
            actor_id = frame.actors[hit[0]].id
            actor_risk[actor_id] = float(np.clip(first_f[0] - first_f[first_occ + j], 0.0, 1.0))
        return Risk(
            time=frame.time,
            f=float(_floats(la.final_risk())[0]),
            cost=float(_array(la.cost)[0, 0]),
            sigma=float(_array(la.sigma_hat)[0, 0]),
            aleatoric=float(_array(la.aleatoric)[0, 0]),
            epistemic=float(_array(la.epistemic)[0, 0]),
            m_star=m_star,
            barrier=barrier,
            shadow_action=None if suggestion is None else [float(v) for v in suggestion],
            shadow_f=shadow_f,
            path=path,
            path_sigma=path_sigma,
            actor_risk=actor_risk,
            action=[float(v) for v in action],
            p_path=float(cumulative[m_star - 1, 0]),
            p_collision=float(p[0]),
            calibrated=self._calibration() is not None,
            horizon_s=None if self._calibration() is None else float(self._calibration().horizon_s),
            alarm=bool(p[0] > threshold),
            alarm_threshold=threshold,
            lead_s=float((crossed[0] + 1) * self.spec.decision_interval) if len(crossed) else None,
            ttc_s=None if inv_ttc <= 0 else 1.0 / inv_ttc,
            ttc_alarm=bool(ttc_thr is not None and inv_ttc > ttc_thr),
            latency_ms=(time.perf_counter() - start) * 1e3,
        )

    def _warning_path(self, obs: np.ndarray, act: np.ndarray, **kw):
        """The path the overlay scores: the agent's warning path (its length and rollout, gtr2l.agents.gtr2l), or
        the world model's lookahead for an agent without one; through the fast or the plain lookahead."""
        if hasattr(self.agent, "warning_lookahead"):
            return self.agent.warning_lookahead(obs, act, lookahead=self._lookahead, **kw)
        return self._lookahead(obs, act, **kw)

    def _shielded_act(self, obs: np.ndarray):
        """The agent's shielded action, its candidates scored through this monitor's lookahead (fast or plain)."""
        if hasattr(self.agent, "warning_lookahead"):
            return self.agent.shielded_act(obs, lookahead=self._lookahead)
        return self.agent.shielded_act(obs)

    def _calibration(self):
        return getattr(self.agent, "risk_calibration", None)

    def _calibrated(self, raw: np.ndarray) -> np.ndarray:
        calib = self._calibration()
        return raw if calib is None else calib(raw)

    def _alarm_threshold(self) -> float:
        """The calibration's threshold (set for a false-alarm rate on validation episodes); 0.5 without one."""
        calib = self._calibration()
        return 0.5 if calib is None else float(calib.threshold)

    def _ttc_threshold(self) -> float | None:
        """Inverse-TTC alarm threshold (1/s) fitted with the calibration; 1/1.5 s without one."""
        calib = self._calibration()
        thr = None if calib is None else getattr(calib, "ttc_threshold", None)
        return 1.0 / 1.5 if thr is None else float(thr)

    def _shield_threshold(self) -> float:
        """Above this risk the agent's test-time shield replaces its action (never, for an agent without one)."""
        if not hasattr(self.agent, "shielded_act"):
            return float("inf")
        return float(getattr(getattr(self.agent, "config", None), "shield_threshold", 0.5))

    def _barrier(self, obs: np.ndarray) -> float:
        """b = B_ψ(s) of the agent's barrier policy (0 for an agent without one)."""
        barrier = getattr(self.agent, "barrier", None)
        if barrier is None:
            return 0.0
        import torch

        return float(_floats(barrier(torch.as_tensor(obs[None], dtype=torch.float32)))[0])

    def _path(self, frame: Frame, next_obs: np.ndarray, var_obs: np.ndarray):
        """Integrate the predicted v_ego / θ_ego of each step ([m, D] mean next states and their per-feature
        variance) from the ego's current pose into path points and their spread (module docstring)."""
        lay, dt = self.layout, self.spec.decision_interval
        x, y = float(frame.ego.x), float(frame.ego.y)
        v0, th0 = frame.ego.speed, frame.ego.heading
        path, sig = [(x, y)], [0.0]
        var_long, travelled, sth_prev = 0.0, 0.0, 0.0
        for nxt, var in zip(next_obs, var_obs):
            std = np.sqrt(var)
            v1 = (float(nxt[lay.speed_index]) + 1.0) * lay.v_max
            th1 = float(nxt[lay.speed_index + 1]) * math.pi
            sv = float(std[lay.speed_index]) * lay.v_max
            sth = float(std[lay.speed_index + 1]) * math.pi
            dth = (th1 - th0 + math.pi) % (2 * math.pi) - math.pi
            for i in range(1, PATH_SUBSTEPS + 1):
                u = i / PATH_SUBSTEPS
                v = max(0.0, v0 + (v1 - v0) * u)
                th = th0 + dth * u
                ds = v * dt / PATH_SUBSTEPS
                x += ds * math.cos(th)
                y += ds * math.sin(th)
                travelled += ds
                path.append((float(x), float(y)))
                lon = var_long + (u * dt * sv) ** 2
                lat = travelled * (sth_prev + (sth - sth_prev) * u)
                sig.append(math.sqrt(lon + lat**2))
            var_long += (dt * sv) ** 2
            v0, th0, sth_prev = v1, th0 + dth, sth
        return path, sig


def _array(x) -> np.ndarray:
    """A model output (tensor or array) as float64 numpy, shape kept."""
    if hasattr(x, "detach"):
        x = x.detach().cpu().numpy()
    return np.asarray(x, dtype=np.float64)
