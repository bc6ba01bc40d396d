"""Uncertainty, potential risk and adaptive horizon (paper Eq. 7-13) as plain tensor functions.

Shapes: member outputs are [N, B, D] (N members, B states, D state dims); results are per state, [B].
Variances are in standardised state-change units (each dim divided by the data's Δs std) and averaged over
the D dims, so every feature counts alike whatever its physical scale.

Eq. 13 and Eq. 8-10 agree under one reading, which we use: the prediction is the uniform mixture
(1/N) Σ_n N(μ_n, σ_n²). Its mean is the mean of member means, its cost the mean of member cost probabilities,
and its variance is exactly σ²_a + σ²_e (law of total variance) with
  σ²_a = mean_n σ_n²            (aleatoric, Eq. 8 first part)
  σ²_e = mean_n (μ_n - μ̄)²      (epistemic, population variance over members, Eq. 8)
so σ̂ = κ·sqrt(σ²_a + σ²_e) is κ times the mixture's std (Eq. 13's γ read as κ).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from gtr2l.models.semantics import StateSemantics


@dataclass
class Aggregate:
    """The ensemble mixture of Eq. 13 for a batch of states."""

    mean: torch.Tensor  # [B, D] mixture mean
    sample: torch.Tensor  # [B, D] one draw: a uniformly chosen member, then its Gaussian
    cost: torch.Tensor  # [B] mean member cost probability
    aleatoric_dims: torch.Tensor  # [B, D] mean member variance
    epistemic_dims: torch.Tensor  # [B, D] variance of member means

    @property
    def aleatoric(self) -> torch.Tensor:
        return self.aleatoric_dims.mean(-1)

    @property
    def epistemic(self) -> torch.Tensor:
        return self.epistemic_dims.mean(-1)


def aggregate(means: torch.Tensor, variances: torch.Tensor, cost_probs: torch.Tensor, sample: bool = True) -> Aggregate:
    """Eq. 8 and 13: mixture mean, one mixture sample (the mean when `sample` is False: no random draws),
    mean cost and the aleatoric / epistemic split."""
    n, b, _ = means.shape
    mean = means.mean(0)
    draw = mean
    if sample:
        member = torch.randint(n, (b,), device=means.device)
        rows = torch.arange(b, device=means.device)
        draw = means[member, rows] + variances[member, rows].sqrt() * torch.randn_like(means[0])
    return Aggregate(
        mean=mean,
        sample=draw,
        cost=cost_probs.mean(0),
        aleatoric_dims=variances.mean(0),
        # the population variance over members (Eq. 8), written out rather than torch.var (timed in
        # benchmarks/results/measurements_from_comments.md); tests/models/test_model_equations.py checks it
        epistemic_dims=((means - mean) ** 2).mean(0),
    )


def kappa(
    obs: torch.Tensor, sem: StateSemantics, u1: float, speed_ref: float, obstacle_range: float, floor: float = 0.0
) -> torch.Tensor:
    """Eq. 10: κ = min(u1·max_i |v_ego - v_i| / speed_ref, u1) over the road users present -> [B].

    No user present gives κ = 0 (no interaction to amplify); semantics without speeds give κ = u1. With
    `floor` > 0, κ ≥ floor whenever a user is present (a close car at the ego's own speed still counts).
    Speed features f <-> (f + 1)·v_max m/s, so |v_ego - v_i| = v_max·|f_ego - f_i|: computed on the features.
    """
    if not sem.speed_indices or sem.ego_speed_index is None:
        return torch.full(obs.shape[:-1], float(u1), dtype=obs.dtype, device=obs.device)
    ego = obs[..., sem.ego_speed_index : sem.ego_speed_index + 1]
    dv = (ego - obs[..., sem.speed_index]).abs()
    k = dv.amax(-1)
    if sem.distance_indices:
        present = sem.occupied(obs, obstacle_range)
        k = (dv * present).amax(-1)
        if floor > 0:
            return torch.clamp(torch.maximum(k * (u1 * sem.v_max / speed_ref), floor * present.any(-1)), max=u1)
    return torch.clamp(k * (u1 * sem.v_max / speed_ref), max=u1)


def sigma_hat(aleatoric: torch.Tensor, epistemic: torch.Tensor, kappa_: torch.Tensor, sigma_ref: float) -> torch.Tensor:
    """Eq. 9, normalised to [0, 1): σ̂ = tanh(κ·sqrt(σ²_a + σ²_e) / sigma_ref) -> [B]."""
    total_std = (aleatoric + epistemic).clamp_min(1e-12).sqrt()
    return torch.tanh(kappa_ * total_std / sigma_ref)


def potential_risk(cost: torch.Tensor, sigma_hat_: torch.Tensor, beta: float) -> torch.Tensor:
    """Eq. 7 / 12: f = β·ĉ + (1-β)·σ̂, in [0, 1] when both parts are (they are clamped to make sure)."""
    return beta * cost.clamp(0.0, 1.0) + (1.0 - beta) * sigma_hat_.clamp(0.0, 1.0)


def path_probability(cost: torch.Tensor, valid: torch.Tensor | None = None) -> torch.Tensor:
    """P(violation somewhere along an m-step path) = 1 - Π_t (1 - ĉ_t), steps independent; [M, B] -> [B].

    `valid` [M, B] masks the steps each path really has (a start with a shorter m* pads with invalid steps).
    """
    c = cost.clamp(0.0, 1.0)
    if valid is not None:
        c = c * valid
    return 1.0 - torch.prod(1.0 - c, dim=0)


def cumulative_path_probability(cost: torch.Tensor, valid: torch.Tensor | None = None) -> torch.Tensor:
    """1 - Π_{s<=t} (1 - ĉ_s) for every step t: [M, B] -> [M, B] (non-decreasing along t)."""
    c = cost.clamp(0.0, 1.0)
    if valid is not None:
        c = c * valid
    return 1.0 - torch.cumprod(1.0 - c, dim=0)


def first_crossing(cumulative: torch.Tensor, threshold: float) -> torch.Tensor:
    """Index of the first step whose cumulative probability exceeds `threshold`, -1 where none does; [M, B] -> [B].

    Step t ends (t + 1) decision intervals ahead, so the predicted lead is (index + 1)·Δt seconds.
    """
    above = cumulative > threshold
    first = above.long().argmax(0)
    return torch.where(above.any(0), first, torch.full_like(first, -1))


def adaptive_horizon(sigma_hat_: torch.Tensor, u2: float, m_base: float, m_min: int, m_max: int) -> torch.Tensor:
    """Eq. 11: m* = ⌊clip(-u2·σ̂ + m_base, m_min, m_max)⌋ -> [B] int64."""
    return torch.floor(torch.clamp(-u2 * sigma_hat_ + m_base, m_min, m_max)).long()
