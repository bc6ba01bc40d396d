"""The game-theoretic world model: K-level ensembles (Eq. 4-6), risk (Eq. 7-13), adaptive imagination (Eq. 11).

Level 0 is an ensemble M⁰(s, a). Level k ≥ 1 is its own ensemble on (s, a, ŝᵏ⁻¹, ĉᵏ⁻¹), where member n of
level k reads member n of level k-1: its mean standardised state change and its cost probability (as 2ĉ-1).
All levels train together on the same real data; a level's inputs from the level below are detached, so
each level's loss trains that level only. One `predict` call pushes a batch through every level in turn.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Callable, cast

import numpy as np
import torch
from torch import nn

from gtr2l.checkpoints import read_marked_checkpoint
from gtr2l.errors import UserError
from gtr2l.models import risk as R
from gtr2l.models.config import WorldModelConfig
from gtr2l.models.ensemble import GaussianEnsemble, Normaliser, hand_gradients, member_nll, training_loss
from gtr2l.models.semantics import StateSemantics

CHECKPOINT_FORMAT = "gtr2l-world-model"
CHECKPOINT_VERSION = 1

Policy = Callable[[torch.Tensor], torch.Tensor]


@dataclass
class Prediction:
    """One-step prediction for B states (top level unless asked otherwise); all tensors have batch dim B."""

    next_obs: torch.Tensor  # [B, D] mixture mean (mean over members)
    next_obs_sample: torch.Tensor  # [B, D] one mixture draw (random member, then its Gaussian)
    cost: torch.Tensor  # [B] ĉ, probability of a collision/violation, mean over members
    aleatoric_var: torch.Tensor  # [B] σ²_a, standardised units, mean over state dims
    epistemic_var: torch.Tensor  # [B] σ²_e, standardised units, mean over state dims
    aleatoric_var_obs: torch.Tensor  # [B, D] σ²_a per feature in observation units
    epistemic_var_obs: torch.Tensor  # [B, D] σ²_e per feature in observation units
    kappa: torch.Tensor  # [B] κ of Eq. 10
    sigma_hat: torch.Tensor  # [B] σ̂ in [0, 1)
    risk: torch.Tensor  # [B] f = β·ĉ + (1-β)·σ̂


@dataclass
class RiskEstimate:
    """The potential risk of (s, a) and its parts, each [B]."""

    f: torch.Tensor
    cost: torch.Tensor
    sigma_hat: torch.Tensor
    aleatoric: torch.Tensor
    epistemic: torch.Tensor
    m_star: torch.Tensor  # int64 horizon of Eq. 11 (m_base everywhere without adaptive_horizon)


@dataclass
class Imagination:
    """Batched model rollouts, padded to [M, B, ...] (M = the longest m* in the batch, step-major).

    Row t, column j is step t of the rollout from start state j; `valid[t, j]` is False once j has run its own
    m*_j steps or ended on an unsafe step (`done`). `risk[t, j]` is f(sᵗ, aᵗ) of that step (Eq. 12), on the
    barrier-adjusted state. `flat()` keeps the valid transitions only, `final_risk()` is f(s^m, a^m) at each
    start's last valid step.
    """

    obs: torch.Tensor  # [M, B, D]
    act: torch.Tensor  # [M, B, A]
    cost: torch.Tensor  # [M, B] ĉ of the step
    next_obs: torch.Tensor  # [M, B, D] after the reachability adjustment (if any)
    risk: torch.Tensor  # [M, B]
    barrier: torch.Tensor  # [M, B] b used on the step (0 without a barrier)
    done: torch.Tensor  # [M, B] bool, ĉ > stop_on_cost
    valid: torch.Tensor  # [M, B] bool
    m_star: torch.Tensor  # [B] int64

    def flat(self) -> dict[str, torch.Tensor]:
        """The valid transitions as [T, ...] tensors: obs, act, cost, next_obs, risk, barrier, done."""
        mask = self.valid
        return {
            name: getattr(self, name)[mask] for name in ("obs", "act", "cost", "next_obs", "risk", "barrier", "done")
        }

    def final_risk(self) -> torch.Tensor:
        """[B] risk of each start state's last valid step."""
        last = self.valid.long().cumsum(0).argmax(0)  # index of the last True (every column has step 0)
        return self.risk[last, torch.arange(self.risk.shape[1], device=self.risk.device)]

    @property
    def n_valid(self) -> int:
        return int(self.valid.sum())


@dataclass
class Lookahead:
    """Deterministic m*-step rollouts with each start's action held, [M, B, ...] step-major (M = max m*).

    What the app's overlay, the test-time shield and the risk benchmark score: "if this action is kept, how
    likely is a violation along the predicted path". Next states are the mixture mean (no sampling, no
    barrier margin), so the same input always gives the same risk; m*_j comes from σ̂ of the first step
    (Eq. 11) and a path does not stop at a risky step (its probability only grows from there).
    """

    next_obs: torch.Tensor  # [M, B, D] mixture mean after each step
    var_obs: torch.Tensor  # [M, B, D] σ²_a + σ²_e per feature, observation units
    cost: torch.Tensor  # [M, B] ĉ of each step
    sigma_hat: torch.Tensor  # [M, B]
    aleatoric: torch.Tensor  # [M, B] σ²_a, standardised units, mean over dims
    epistemic: torch.Tensor  # [M, B] σ²_e
    risk: torch.Tensor  # [M, B] f(sᵗ, aᵗ) of each step (Eq. 12 at t = m)
    valid: torch.Tensor  # [M, B] bool, step t < m*_j
    m_star: torch.Tensor  # [B] int64
    first_risk: torch.Tensor | None = None  # [B + extra] f(s, a) of every row given, the one-step-only rows too

    def final_risk(self) -> torch.Tensor:
        """[B] f(s^m, a^m): f of each start's last step (Eq. 12)."""
        return self.risk[self.m_star - 1, torch.arange(self.risk.shape[1], device=self.risk.device)]

    def path_probability(self) -> torch.Tensor:
        """[B] 1 - Π_t (1 - ĉ_t) over each start's m* steps."""
        return R.path_probability(self.cost, self.valid)

    def cumulative(self) -> torch.Tensor:
        """[M, B] the path probability up to and including each step."""
        return R.cumulative_path_probability(self.cost, self.valid)


def _tensor(x, name: str) -> torch.Tensor:
    t = torch.as_tensor(np.asarray(x) if not isinstance(x, torch.Tensor) else x, dtype=torch.float32)
    if not torch.isfinite(t).all():
        raise ValueError(f"{name} holds NaN or infinite values")
    return t


class WorldModel(nn.Module):
    """K levels of N-member Gaussian ensembles over (Δs, c), with normalisers, risk and imagination."""

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        semantics: StateSemantics | None = None,
        config: WorldModelConfig | None = None,
    ):
        super().__init__()
        self.obs_dim, self.act_dim = int(obs_dim), int(act_dim)
        self.semantics = semantics if semantics is not None else StateSemantics()
        self.semantics.check(self.obs_dim)
        self.config = config if config is not None else WorldModelConfig()
        cfg = self.config
        base_in = self.obs_dim + self.act_dim
        self.levels = nn.ModuleList(
            GaussianEnsemble(cfg.ensemble_size, base_in + (self.obs_dim + 1 if k else 0), self.obs_dim, cfg.hidden)
            for k in range(cfg.n_levels)
        )
        self.input_norm = Normaliser(base_in)
        self.target_norm = Normaliser(self.obs_dim)
        self.optimizer = self.make_optimizer(self.levels.parameters())

    def make_optimizer(self, params) -> torch.optim.Optimizer:
        """Adam with the config's lr and weight decay; fused (one kernel over all tensors) on CPU too."""
        return torch.optim.Adam(params, lr=self.config.lr, weight_decay=self.config.weight_decay, fused=True)

    @property
    def n_levels(self) -> int:
        return len(self.levels)

    def ensembles(self) -> list[GaussianEnsemble]:
        """The levels' ensembles, 0..K-1 (`levels` as a typed list: an nn.ModuleList yields plain Modules)."""
        return cast(list[GaussianEnsemble], list(self.levels))

    # --- the K-level forward pass -------------------------------------------------------------------------
    def level_outputs(
        self, x: torch.Tensor, upto: int | None = None, detach: bool = False
    ) -> list[tuple[torch.Tensor, torch.Tensor, torch.Tensor]]:
        """Standardised input [B, in] or [N, B, in] -> [(mean, logvar, logit)] for levels 0..upto (Eq. 4-6)."""
        top = self._top(upto)
        base = self._base(x)
        outs: list[tuple[torch.Tensor, torch.Tensor, torch.Tensor]] = [self.levels[0](x)]
        for k in range(1, top + 1):
            mean, _, logit = outs[-1]
            prev = self._level_input(base, mean, torch.sigmoid(logit))
            outs.append(self.levels[k](prev.detach() if detach else prev))
        return outs

    def _top(self, upto: int | None) -> int:
        top = self.n_levels - 1 if upto is None else upto
        if not 0 <= top < self.n_levels:
            raise ValueError(f"level {upto} does not exist; this model has levels 0..{self.n_levels - 1}")
        return top

    def _base(self, x: torch.Tensor) -> torch.Tensor:
        """The (s, a) part of every level's input, one row block per member: [N, B, in]."""
        return x if x.dim() == 3 else x.unsqueeze(0).expand(self.config.ensemble_size, -1, -1)

    @staticmethod
    def _level_input(base: torch.Tensor, mean: torch.Tensor, cost_prob: torch.Tensor) -> torch.Tensor:
        """Input of level k ≥ 1: (s, a) with member n's level k-1 mean Δs and 2ĉ-1, [N, B, in + D + 1]."""
        return torch.cat([base, mean, (2.0 * cost_prob - 1.0).unsqueeze(-1)], dim=-1)

    def update_step(self, x: torch.Tensor, y: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        """One Adam step on all levels and members. x [N, B, in], y [N, B, D] standardised; c [N, B] in [0, 1].

        Each member gets its own rows (bootstrapped by the caller). The loss is `ensemble.training_loss` over
        every level, a level's inputs from the level below detached; autograd differentiates it, or, with
        config.hand_gradients, the hand-derived fast path does (tested equal). Returns the loss.
        """
        cfg = self.config
        if cfg.hand_gradients:
            loss = self._set_hand_gradients(x, y, c)
        else:
            self.optimizer.zero_grad(set_to_none=True)
            loss = training_loss(
                self.levels, self.level_outputs(x, detach=True), y, c, cfg.cost_weight, cfg.logvar_bound_weight
            )
            loss.backward()
        self.optimizer.step()
        return loss.detach()

    def _set_hand_gradients(self, x: torch.Tensor, y: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        """The fast path of `update_step` (ensemble.hand_gradients): every gradient set as `.grad`, no graph;
        the loss part once for all levels. Returns the loss."""
        d = self.obs_dim
        outs, saved, inp = [], [], x
        ensembles = self.ensembles()
        for k, ens in enumerate(ensembles):
            out, inputs, slopes = ens.forward_train(inp)
            outs.append(out)
            saved.append((inputs, slopes))
            if k + 1 < self.n_levels:
                inp = self._level_input(x, out[..., :d], torch.sigmoid(out[..., 2 * d]))
        loss, delta = hand_gradients(
            ensembles, torch.stack(outs), y, c, self.config.cost_weight, self.config.logvar_bound_weight
        )
        for k in reversed(range(self.n_levels)):  # the last level's activations are the most recent in cache
            ensembles[k].backward_layers(delta[k], *saved.pop())
        return loss

    # --- training -----------------------------------------------------------------------------------------
    def fit(self, obs, act, next_obs, cost, max_updates: int | None = None, progress: bool = False) -> dict:
        """Fit normalisers, then train every level on (s, a) -> (s' - s, c) with early stopping.

        Inputs are numpy arrays or tensors: obs/next_obs [n, D], act [n, A], cost [n] (clamped to [0, 1]: the
        probability of a collision or violation). Each member draws its own bootstrap of the training split
        and its own mini-batches. Training stops when the held-out NLL (summed over levels) has not improved by
        1% for `patience` epochs, after `max_epochs`, or after `max_updates` gradient steps; the best weights
        seen on the held-out split are kept. Returns per-level train/holdout NLL and holdout MSE (obs units).
        """
        cfg = self.config
        obs, act, next_obs = _tensor(obs, "obs"), _tensor(act, "act"), _tensor(next_obs, "next_obs")
        cost = _tensor(cost, "cost").reshape(-1).clamp(0.0, 1.0)
        n = obs.shape[0]
        if obs.shape != (n, self.obs_dim) or next_obs.shape != (n, self.obs_dim):
            raise ValueError(
                f"obs and next_obs must be [n, {self.obs_dim}], got {tuple(obs.shape)} and {tuple(next_obs.shape)}"
            )
        if act.dim() == 1 and self.act_dim == 1:
            act = act.unsqueeze(1)
        if act.shape != (n, self.act_dim) or cost.shape != (n,):
            raise ValueError(
                f"act must be [n, {self.act_dim}] and cost [n] for n = {n} transitions, got "
                f"{tuple(act.shape)} and {tuple(cost.shape)}"
            )
        if n < 2:
            raise ValueError("fit needs at least 2 transitions")
        inputs = torch.cat([obs, act], dim=1)
        targets = next_obs - obs

        perm = torch.randperm(n)
        n_hold = min(cfg.holdout_max, int(n * cfg.holdout_fraction)) if cfg.holdout_fraction > 0 else 0
        n_hold = min(max(n_hold, 1 if cfg.holdout_fraction > 0 else 0), n - 1)
        hold, train = perm[:n_hold], perm[n_hold:]
        self.input_norm.fit(inputs[train])
        self.target_norm.fit(targets[train])
        x_all, y_all = self.input_norm(inputs), self.target_norm(targets)
        x_tr, y_tr, c_tr = x_all[train], y_all[train], cost[train]
        n_tr, members, bs = len(train), cfg.ensemble_size, cfg.batch_size
        boot = torch.randint(n_tr, (members, n_tr))  # one bootstrap of the training split per member
        steps = max(1, math.ceil(n_tr / bs))

        best, best_state, since, updates, epochs = math.inf, None, 0, 0, 0
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=cfg.max_epochs, desc="world model", unit="epoch")
        for epoch in range(cfg.max_epochs):
            order = torch.gather(boot, 1, torch.argsort(torch.rand(members, n_tr), dim=1))
            for s in range(steps):
                idx = order[:, s * bs : (s + 1) * bs]
                self.update_step(x_tr[idx], y_tr[idx], c_tr[idx])
                updates += 1
                if max_updates is not None and updates >= max_updates:
                    break
            epochs = epoch + 1
            with torch.no_grad():
                score = sum(self._nll(x_all[hold], y_all[hold], cost[hold]) if n_hold else self._nll(x_tr, y_tr, c_tr))
            if bar is not None:
                bar.update(1)
                bar.set_postfix(holdout_nll=f"{score:.3f}")
            if score < best - 0.01 * abs(best) or best_state is None:
                best, since = score, 0
                best_state = copy.deepcopy(self.levels.state_dict())
            else:
                since += 1
            if since >= cfg.patience or (max_updates is not None and updates >= max_updates):
                break
        if bar is not None:
            bar.close()
        if best_state is not None:
            self.levels.load_state_dict(best_state)
        with torch.no_grad():
            train_nll = self._nll(x_tr[: cfg.holdout_max], y_tr[: cfg.holdout_max], c_tr[: cfg.holdout_max])
            hold_nll = self._nll(x_all[hold], y_all[hold], cost[hold]) if n_hold else [math.nan] * self.n_levels
            hold_mse = self._mse(inputs[hold], targets[hold]) if n_hold else [math.nan] * self.n_levels
        return {
            "epochs": epochs,
            "updates": updates,
            "n_train": n_tr,
            "n_holdout": n_hold,
            "train_nll": train_nll,
            "holdout_nll": hold_nll,
            "holdout_mse": hold_mse,
        }

    def _nll(self, x: torch.Tensor, y: torch.Tensor, c: torch.Tensor) -> list[float]:
        """Mean member NLL (Gaussian + cost BCE) per level on standardised data."""
        return [float(member_nll(*out, y, c, self.config.cost_weight).mean()) for out in self.level_outputs(x)]

    def _mse(self, inputs: torch.Tensor, targets: torch.Tensor) -> list[float]:
        """Mean squared error of the ensemble-mean state change per level, observation units."""
        outs = self.level_outputs(self.input_norm(inputs))
        return [float(((self.target_norm.inverse(m.mean(0)) - targets) ** 2).mean()) for m, _, _ in outs]

    # --- prediction and risk ------------------------------------------------------------------------------
    def _members(
        self, obs: torch.Tensor, act: torch.Tensor, level: int | None = None
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """The mixture components for [B, D] obs and [B, A] act: mean [C,B,D] (standardised Δs), variance
        [C,B,D], cost probability [C,B]. With an explicit `level`, that level's N members (C = N); otherwise
        config.risk_levels decides: "all" pools every member of levels 0..top (C = K·N, Eq. 8's variance over
        members and levels), "top" the top level's members only (lower levels then compute no variance)."""
        top = self._top(level)
        pool = level is None and self.config.risk_levels == "all"
        x = self.input_norm(torch.cat([obs, act], dim=-1))
        base, inp = self._base(x), x
        parts: list[tuple[torch.Tensor, torch.Tensor, torch.Tensor]] = []
        levels = self.ensembles()
        for k in range(top + 1):
            mean, var, logit = levels[k].predict(inp, variance=pool or k == top)
            prob = torch.sigmoid(logit)
            if pool or k == top:
                parts.append((mean, var, prob))
            if k < top:
                inp = self._level_input(base, mean, prob)
        if len(parts) == 1:
            return parts[0]
        means, variances, probs = (torch.cat(t, dim=0) for t in zip(*parts))
        return means, variances, probs

    def _risk_parts(self, obs: torch.Tensor, agg: R.Aggregate):
        """κ, σ̂ and f for B states from their mixture summary (Eq. 7-10, 12)."""
        cfg = self.config
        k = R.kappa(obs, self.semantics, cfg.u1, cfg.kappa_speed_ref, cfg.obstacle_range, cfg.kappa_floor)
        s_hat = R.sigma_hat(agg.aleatoric, agg.epistemic, k, cfg.sigma_ref)
        return k, s_hat, R.potential_risk(agg.cost, s_hat, cfg.beta)

    def predict(self, obs, act, level: int | None = None) -> Prediction:
        """One step from B states through levels 0..level (default: the top); differentiable in obs and act."""
        obs, act = torch.as_tensor(obs, dtype=torch.float32), torch.as_tensor(act, dtype=torch.float32)
        squeeze = obs.dim() == 1
        if squeeze:
            obs, act = obs.unsqueeze(0), act.reshape(1, -1)
        agg = R.aggregate(*self._members(obs, act.reshape(obs.shape[0], -1), level))
        k, s_hat, f = self._risk_parts(obs, agg)
        scale2 = self.target_norm.std**2
        pred = Prediction(
            next_obs=obs + self.target_norm.inverse(agg.mean),
            next_obs_sample=obs + self.target_norm.inverse(agg.sample),
            cost=agg.cost,
            aleatoric_var=agg.aleatoric,
            epistemic_var=agg.epistemic,
            aleatoric_var_obs=agg.aleatoric_dims * scale2,
            epistemic_var_obs=agg.epistemic_dims * scale2,
            kappa=k,
            sigma_hat=s_hat,
            risk=f,
        )
        if squeeze:
            pred = Prediction(**{f.name: getattr(pred, f.name)[0] for f in fields(Prediction)})
        return pred

    def horizon(self, sigma_hat: torch.Tensor) -> torch.Tensor:
        """m* per state (Eq. 11); without adaptive_horizon, m_base (clipped) everywhere."""
        cfg = self.config
        s = sigma_hat if cfg.adaptive_horizon else torch.zeros_like(sigma_hat)
        return R.adaptive_horizon(s, cfg.u2, cfg.m_base, cfg.m_min, cfg.m_max)

    def risk(self, obs, act) -> RiskEstimate:
        """f(s, a) and its parts for B states (Eq. 7-12); differentiable in act (and obs)."""
        p = self.predict(obs, act)
        return RiskEstimate(
            f=p.risk,
            cost=p.cost,
            sigma_hat=p.sigma_hat,
            aleatoric=p.aleatoric_var,
            epistemic=p.epistemic_var,
            m_star=self.horizon(p.sigma_hat.detach()),
        )

    def lookahead(
        self,
        obs,
        act,
        level: int | None = None,
        shared_horizon: bool = False,
        roll_rows: int | None = None,
        steps: int | None = None,
        policy: Policy | None = None,
    ) -> Lookahead:
        """Hold each row's action for its m* steps from obs [B, D] (see Lookahead); no gradient. `level`
        scores one reasoning level's members alone (default: config.risk_levels). `shared_horizon`: every row
        runs row 0's m* (variants of one situation compared over the same path). `roll_rows`: only the first
        this many rows roll on after the first step; the others get f(s, a) alone, in `first_risk`, from the same
        first batched call (the app's occlusion rows: one model call per step either way). `steps`: run exactly
        this many steps for every row (overrides Eq. 11 and config.warning_steps). `policy`: the given action is
        the first one only; each later step takes policy(predicted state) instead of holding it."""
        if steps is not None and steps < 1:
            raise ValueError(f"lookahead steps must be at least 1, got {steps}")
        with torch.inference_mode():
            obs = torch.as_tensor(obs, dtype=torch.float32).reshape(-1, self.obs_dim)
            act = torch.as_tensor(act, dtype=torch.float32).reshape(obs.shape[0], self.act_dim)
            scale2 = self.target_norm.std**2
            names = ("next_obs", "var_obs", "cost", "sigma_hat", "aleatoric", "epistemic", "risk")
            rows: dict[str, list[torch.Tensor]] = {k: [] for k in names}
            fixed_steps, m_star, steps, t, first_risk = steps, None, 1, 0, None
            while t < steps:
                if t > 0 and policy is not None:
                    act = torch.as_tensor(policy(obs), dtype=torch.float32).reshape(obs.shape[0], self.act_dim)
                agg = R.aggregate(*self._members(obs, act, level), sample=False)
                _, s_hat, f = self._risk_parts(obs, agg)
                if t == 0 and roll_rows is not None:
                    first_risk = f.clone()
                    obs, act, f, s_hat = obs[:roll_rows], act[:roll_rows], f[:roll_rows], s_hat[:roll_rows]
                    agg = R.Aggregate(*(getattr(agg, n.name)[:roll_rows] for n in fields(R.Aggregate)))
                if m_star is None:
                    m_star = self.horizon(s_hat)
                    if fixed_steps is not None:
                        m_star = torch.full_like(m_star, int(fixed_steps))
                    elif self.config.warning_steps is not None:
                        m_star = torch.full_like(m_star, int(self.config.warning_steps))
                    elif shared_horizon and len(m_star):
                        m_star = torch.full_like(m_star, int(m_star[0]))
                    steps = int(m_star.max()) if len(obs) else 0
                obs = obs + self.target_norm.inverse(agg.mean)
                values = (
                    obs,
                    (agg.aleatoric_dims + agg.epistemic_dims) * scale2,
                    agg.cost,
                    s_hat,
                    agg.aleatoric,
                    agg.epistemic,
                    f,
                )
                for name, value in zip(names, values):
                    rows[name].append(value)
                t += 1
            stacked = {k: torch.stack(v).clone() for k, v in rows.items()}
            assert m_star is not None  # (set in the first step)
            m_star = m_star.clone()
            valid = torch.arange(max(steps, 1)).unsqueeze(1) < m_star
        if first_risk is None:
            first_risk = stacked["risk"][0]
        return Lookahead(valid=valid, m_star=m_star, first_risk=first_risk, **stacked)

    # --- imagination --------------------------------------------------------------------------------------
    def imagine(self, start_obs, policy: Policy, barrier=None, grad: bool = False) -> Imagination:
        """Roll each start state out for its own m* steps under `policy` (Algorithm 1, inner loop).

        m*_j comes from σ̂(s⁰_j, π(s⁰_j)) (Eq. 11). Each step: aᵗ = π(sᵗ), one K-level prediction, next state
        drawn from the mixture (or its mean, imagine_sample=False), then, with a barrier and reachability on,
        the distances of present road users shrink by b(sᵗ)·σ̂·|N(0,1)|·u3 metres (Eq. 14-15). A start stops
        early after a step with ĉ > stop_on_cost. Without grad it runs in torch.inference_mode() and returns
        ordinary tensors (safe to feed to networks being trained).
        """
        start = torch.as_tensor(start_obs, dtype=torch.float32)
        if grad:
            rows, m_star = self._imagine(start, policy, barrier)
        else:
            with torch.inference_mode():
                rows, m_star = self._imagine(start, policy, barrier)
            m_star = m_star.clone()  # out of inference mode: an ordinary tensor, as torch.stack makes the rest
        return Imagination(m_star=m_star, **{name: torch.stack(steps) for name, steps in rows.items()})

    def _imagine(
        self, obs: torch.Tensor, policy: Policy, barrier
    ) -> tuple[dict[str, list[torch.Tensor]], torch.Tensor]:
        """The rollout loop: each Imagination field as a list of per-step rows, and m*."""
        cfg = self.config
        use_barrier = barrier is not None and cfg.reachability
        n_start = obs.shape[0]
        zeros = obs.new_zeros(n_start)
        never = torch.zeros(n_start, dtype=torch.bool)
        alive = torch.ones(n_start, dtype=torch.bool)
        names = ("obs", "act", "cost", "next_obs", "risk", "barrier", "done", "valid")
        rows: dict[str, list[torch.Tensor]] = {k: [] for k in names}
        m_star, in_horizon, t, steps = None, None, 0, 1
        while t < steps:
            act = torch.as_tensor(policy(obs), dtype=torch.float32).reshape(n_start, self.act_dim)
            agg = R.aggregate(*self._members(obs, act))
            _, s_hat, f = self._risk_parts(obs, agg)
            if m_star is None:
                m_star = self.horizon(s_hat.detach())
                steps = int(m_star.max()) if n_start else 0
                in_horizon = torch.arange(max(steps, 1)).unsqueeze(1) < m_star  # [M, B]: step t < m*_j
            nxt = obs + self.target_norm.inverse(agg.sample if cfg.imagine_sample else agg.mean)
            b = barrier(obs) if use_barrier else zeros
            if use_barrier:
                nxt = barrier.adjust(nxt, b, s_hat)
            assert in_horizon is not None  # (set in the first step)
            valid = alive & in_horizon[t]
            done = agg.cost > cfg.stop_on_cost if cfg.stop_on_cost is not None else never
            for name, value in zip(names, (obs, act, agg.cost, nxt, f, b, done, valid)):
                rows[name].append(value)
            alive = valid & ~done
            obs, t = nxt, t + 1
        assert m_star is not None  # (set in the first step)
        return rows, m_star

    # --- persistence --------------------------------------------------------------------------------------
    def save(self, path: str | Path) -> None:
        """Weights, normalisers, config and semantics in one file, loadable with torch.load(weights_only=True)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        torch.save(
            {
                "format": CHECKPOINT_FORMAT,
                "version": CHECKPOINT_VERSION,
                "obs_dim": self.obs_dim,
                "act_dim": self.act_dim,
                "config": self.config.to_dict(),
                "semantics": self.semantics.to_dict(),
                "state_dict": self.state_dict(),
            },
            path,
        )

    @classmethod
    def load(cls, path: str | Path) -> "WorldModel":
        """Read a file written by `save`; anything else raises UserError naming the file."""
        what = f"world-model checkpoint {str(path)!r}"
        data = read_marked_checkpoint(
            path,
            CHECKPOINT_FORMAT,
            "a GTR2L world model",
            "pass a file written by WorldModel.save (e.g. from a training run)",
        )
        if data.get("version") != CHECKPOINT_VERSION:
            raise UserError(
                f"{what} has format version {data.get('version')}, this build reads "
                f"{CHECKPOINT_VERSION}; retrain the world model"
            )
        try:
            model = cls(
                data["obs_dim"],
                data["act_dim"],
                StateSemantics.from_dict(data["semantics"]),
                WorldModelConfig.from_dict(data["config"]),
            )
            model.load_state_dict(data["state_dict"])
        except (KeyError, ValueError, TypeError, RuntimeError) as exc:
            raise UserError(
                f"{what} is damaged or from an incompatible version ({exc}); retrain the world model"
            ) from None
        model.eval()
        return model
