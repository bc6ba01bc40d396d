"""A numpy fast path for `WorldModel.lookahead`, for the app's RiskMonitor (its latency: benchmarks/app_frame.py).

`WorldModel.lookahead` (torch) is the plain path and the reference: this module computes the same rollout —
the K-level mixture (Eq. 4-8, 13), κ, σ̂ and f (Eq. 7-10, 12), m* (Eq. 11), the mixture-mean next states —
with the same arithmetic in numpy float32, on a snapshot of the weights taken when it is built. The rollout
is many tiny operations per step on a handful of rows, where numpy's per-call overhead is below torch's
dispatch; the six small matmuls per step stay in torch (see `_matmul`). Timings:
benchmarks/results/risk_quality.md (RiskMonitor latency) and measurements_from_comments.md.
tests/models/test_lookahead_fast.py compares the two on random and real models (every output field, every
option). A change to the model's forward pass or to risk.py must be made here too, or the app switched back to
the plain path (`RiskMonitor(..., fast=False)`).

    fast = FastLookahead(world_model)       # snapshot; call refresh() after the weights change
    la = fast(obs, act, shared_horizon=True, roll_rows=2, steps=None, policy=None)   # a Lookahead, as the plain path
"""

from __future__ import annotations

import numpy as np
import torch
from scipy.special import expit

from gtr2l.models.world_model import Lookahead, WorldModel


class FastLookahead:
    """`WorldModel.lookahead` in numpy on a snapshot of the model's weights (module docstring)."""

    def __init__(self, model: WorldModel):
        self.model = model
        self.refresh()

    def refresh(self) -> None:
        """Take a new snapshot of the weights, normalisers and config."""
        m = self.model
        f32 = lambda t: t.detach().cpu().numpy().astype(np.float32)  # noqa: E731
        w32 = lambda t: t.detach().cpu().to(torch.float32).clone()  # noqa: E731  (weights stay torch: see _matmul)
        self.levels = []
        for ens in m.ensembles():
            layers = [(w32(lay.weight), f32(lay.bias)) for lay in ens.hidden]
            self.levels.append(
                (
                    layers,
                    (w32(ens.head.weight), f32(ens.head.bias)),
                    np.exp(f32(ens.max_logvar)),
                    np.exp(f32(ens.min_logvar)),
                    f32(ens.max_logvar),
                )
            )
        self.in_mean, self.in_std = f32(m.input_norm.mean), f32(m.input_norm.std)
        self.t_mean, self.t_std = f32(m.target_norm.mean), f32(m.target_norm.std)
        sem = m.semantics
        self.speed_idx = np.asarray(sem.speed_indices, dtype=np.int64)
        self.dist_idx = np.asarray(sem.distance_indices, dtype=np.int64)
        self.ego_idx = sem.ego_speed_index
        self.v_max = float(sem.v_max)

    # --- one step ---------------------------------------------------------------------------------------------
    @staticmethod
    def _matmul(x: np.ndarray, w: torch.Tensor) -> np.ndarray:
        """x [B, in] or [N, B, in] times the member weights [N, in, out], through torch: torch keeps to the
        threads it is given (the app's worker: 1), while numpy's OpenBLAS starts its own thread pool for
        larger batches (the cost of that: benchmarks/results/risk_quality.md). The results agree either way:
        tests/models/test_lookahead_fast.py."""
        return torch.matmul(torch.from_numpy(x), w).numpy()

    def _level(self, k: int, inp: np.ndarray, variance: bool):
        """Level k's members on inp [B, in] (shared) or [N, B, in] -> mean, variance (or None), cost probability."""
        layers, (wh, bh), exp_max, exp_min, max_lv = self.levels[k]
        h = inp
        for w, b in layers:
            h = self._matmul(h, w) + b
            h *= expit(h)  # SiLU
        out = self._matmul(h, wh) + bh
        d = self.model.obs_dim
        var = exp_min + exp_max * expit(out[..., d : 2 * d] - max_lv) if variance else None
        return out[..., :d], var, expit(out[..., 2 * d])

    def _members(self, obs: np.ndarray, act: np.ndarray, level: int | None):
        """As WorldModel._members: the mixture components [C, B, ...] of the pooled (or one) level(s)."""
        cfg = self.model.config
        top = len(self.levels) - 1 if level is None else level
        if not 0 <= top < len(self.levels):
            raise ValueError(f"level {level} does not exist; this model has levels 0..{len(self.levels) - 1}")
        pool = level is None and cfg.risk_levels == "all"
        x = (np.concatenate([obs, act], axis=-1) - self.in_mean) / self.in_std
        base = np.broadcast_to(x, (cfg.ensemble_size, *x.shape))
        inp, parts = x, []
        for k in range(top + 1):
            mean, var, prob = self._level(k, inp, variance=pool or k == top)
            if pool or k == top:
                parts.append((mean, var, prob))
            if k < top:
                inp = np.concatenate([base, mean, (2.0 * prob - 1.0)[..., None]], axis=-1)
        if len(parts) == 1:
            return parts[0]
        return tuple(np.concatenate(t, axis=0) for t in zip(*parts))

    def _kappa(self, obs: np.ndarray) -> np.ndarray:
        """Eq. 10, as gtr2l.models.risk.kappa."""
        cfg = self.model.config
        if not len(self.speed_idx) or self.ego_idx is None:
            return np.full(obs.shape[0], cfg.u1, dtype=np.float32)
        scale = cfg.u1 * self.v_max / cfg.kappa_speed_ref
        dv = np.abs(obs[:, self.ego_idx : self.ego_idx + 1] - obs[:, self.speed_idx])
        if len(self.dist_idx):
            present = obs[:, self.dist_idx] < 2.0 * cfg.obstacle_range - 1.0
            k = (dv * present).max(-1)
            if cfg.kappa_floor > 0:
                return np.minimum(np.maximum(k * scale, cfg.kappa_floor * present.any(-1)), cfg.u1).astype(np.float32)
        else:
            k = dv.max(-1)
        return np.minimum(k * scale, cfg.u1)

    def _step(self, obs: np.ndarray, act: np.ndarray, level: int | None):
        """Mixture summary and risk of one step: mean Δs (std. units), σ²_a / σ²_e per dim, ĉ, σ̂, f."""
        cfg = self.model.config
        means, variances, probs = self._members(obs, act, level)
        inv_c, inv_d = 1.0 / means.shape[0], 1.0 / means.shape[-1]  # means as sums · 1/n, not np.mean
        mean = means.sum(0) * inv_c
        ale_dims, epi_dims = variances.sum(0) * inv_c, np.square(means - mean).sum(0) * inv_c
        cost = probs.sum(0) * inv_c
        ale, epi = ale_dims.sum(-1) * inv_d, epi_dims.sum(-1) * inv_d
        s_hat = np.tanh(self._kappa(obs) * np.sqrt(np.maximum(ale + epi, 1e-12)) / cfg.sigma_ref)
        clip01 = lambda v: np.minimum(np.maximum(v, 0.0), 1.0)  # noqa: E731  (np.clip's wrapper is slower)
        f = cfg.beta * clip01(cost) + (1.0 - cfg.beta) * clip01(s_hat)
        return mean, ale_dims, epi_dims, cost, ale, epi, s_hat.astype(np.float32), f.astype(np.float32)

    # --- the rollout ------------------------------------------------------------------------------------------
    def __call__(
        self,
        obs,
        act,
        level: int | None = None,
        shared_horizon: bool = False,
        roll_rows: int | None = None,
        steps: int | None = None,
        policy=None,
    ) -> Lookahead:
        """The same arguments and result as WorldModel.lookahead."""
        m, cfg = self.model, self.model.config
        if steps is not None and steps < 1:
            raise ValueError(f"lookahead steps must be at least 1, got {steps}")
        obs = np.asarray(obs, dtype=np.float32).reshape(-1, m.obs_dim)
        act = np.asarray(act, dtype=np.float32).reshape(obs.shape[0], m.act_dim)
        scale2 = self.t_std**2
        names = ("next_obs", "var_obs", "cost", "sigma_hat", "aleatoric", "epistemic", "risk")
        rows: dict[str, list[np.ndarray]] = {k: [] for k in names}
        m_star, n_steps, t, first_risk = None, 1, 0, None
        while t < n_steps:
            if t > 0 and policy is not None:
                with torch.inference_mode():
                    act = np.asarray(policy(torch.from_numpy(obs)), dtype=np.float32).reshape(obs.shape[0], m.act_dim)
            mean, ale_dims, epi_dims, cost, ale, epi, s_hat, f = self._step(obs, act, level)
            if t == 0 and roll_rows is not None:
                first_risk = f.copy()
                obs, act, mean, ale_dims, epi_dims, cost, ale, epi, s_hat, f = (
                    v[:roll_rows] for v in (obs, act, mean, ale_dims, epi_dims, cost, ale, epi, s_hat, f)
                )
            if m_star is None:
                m_star = m.horizon(torch.from_numpy(s_hat))
                if steps is not None:
                    m_star = torch.full_like(m_star, int(steps))
                elif cfg.warning_steps is not None:
                    m_star = torch.full_like(m_star, int(cfg.warning_steps))
                elif shared_horizon and len(m_star):
                    m_star = torch.full_like(m_star, int(m_star[0]))
                n_steps = int(m_star.max()) if len(obs) else 0
            obs = obs + (mean * self.t_std + self.t_mean)
            for name, value in zip(names, (obs, (ale_dims + epi_dims) * scale2, cost, s_hat, ale, epi, f)):
                rows[name].append(value)
            t += 1
        stacked = {k: torch.from_numpy(np.stack(v).astype(np.float32)) for k, v in rows.items()}
        assert m_star is not None  # (set in the first step)
        valid = torch.arange(max(n_steps, 1)).unsqueeze(1) < m_star
        first = stacked["risk"][0] if first_risk is None else torch.from_numpy(first_risk)
        return Lookahead(valid=valid, m_star=m_star, first_risk=first, **stacked)
