"""A batched ensemble of diagonal-Gaussian networks (paper Eq. 1-3), one tensor program for all N members.

Every weight is shaped [N, in, out] and every activation [N, B, features], so one `torch.baddbmm` per layer
computes all members at once (no Python loop over members). Each member outputs, for an input (s, a, ...):
  mean and log-variance of the standardised state change Δs (diagonal Gaussian), and
  one logit of the cost, trained as the probability of a collision or violation (Bernoulli NLL = BCE).
The log-variance is kept inside learned soft bounds (PETS, Chua et al. 2018):
  logvar = max_lv - softplus(max_lv - raw);  logvar = min_lv + softplus(logvar - min_lv),
with (max_lv - min_lv) penalised in the loss so the bounds stay tight around the data.
"""
from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn


class Normaliser(nn.Module):
    """Standardises features with a mean and std fitted from data (buffers, so they are saved)."""

    def __init__(self, dim: int):
        super().__init__()
        self.register_buffer("mean", torch.zeros(dim))
        self.register_buffer("std", torch.ones(dim))

    def fit(self, x: torch.Tensor) -> None:
        std = x.std(0, unbiased=False)
        self.mean.copy_(x.mean(0))
        # a constant feature keeps unit scale instead of dividing by zero
        self.std.copy_(torch.where(std < 1e-6, torch.ones_like(std), std))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.mean) / self.std

    def inverse(self, z: torch.Tensor) -> torch.Tensor:
        return z * self.std + self.mean


class EnsembleLinear(nn.Module):
    """N independent affine maps applied in one batched matmul: [N, B, in] -> [N, B, out]."""

    def __init__(self, n_members: int, in_dim: int, out_dim: int):
        super().__init__()
        bound = 1.0 / math.sqrt(in_dim)  # nn.Linear's default init, drawn independently per member
        self.weight = nn.Parameter(torch.empty(n_members, in_dim, out_dim).uniform_(-bound, bound))
        self.bias = nn.Parameter(torch.empty(n_members, 1, out_dim).uniform_(-bound, bound))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.dim() == 2:  # one input shared by all members
            x = x.unsqueeze(0).expand(self.weight.shape[0], -1, -1)
        return torch.baddbmm(self.bias, x, self.weight)


class GaussianEnsemble(nn.Module):
    """N members mapping a standardised input to (mean, logvar) of a standardised target and a cost logit."""

    def __init__(self, n_members: int, in_dim: int, out_dim: int, hidden: tuple[int, ...]):
        super().__init__()
        self.n_members, self.in_dim, self.out_dim = n_members, in_dim, out_dim
        widths = [in_dim, *hidden]
        self.hidden = nn.ModuleList(EnsembleLinear(n_members, a, b) for a, b in zip(widths[:-1], widths[1:]))
        self.head = EnsembleLinear(n_members, widths[-1], 2 * out_dim + 1)
        self.max_logvar = nn.Parameter(torch.full((1, 1, out_dim), 0.5))
        self.min_logvar = nn.Parameter(torch.full((1, 1, out_dim), -10.0))

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """x [B, in] (shared) or [N, B, in] -> mean [N, B, out], logvar [N, B, out], cost logit [N, B]."""
        h = x
        for layer in self.hidden:
            h = F.silu(layer(h))
        out = self.head(h)
        d = self.out_dim
        mean, raw_logvar, logit = out[..., :d], out[..., d : 2 * d], out[..., 2 * d]
        logvar = self.max_logvar - F.softplus(self.max_logvar - raw_logvar)
        logvar = self.min_logvar + F.softplus(logvar - self.min_logvar)
        return mean, logvar, logit

    def bound_penalty(self) -> torch.Tensor:
        return (self.max_logvar - self.min_logvar).sum()


def gaussian_nll(mean: torch.Tensor, logvar: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Per-member Gaussian NLL (Eq. 3) without the constant, averaged over batch and dims -> [N]."""
    return (0.5 * ((mean - target) ** 2 * torch.exp(-logvar) + logvar)).mean(dim=(-2, -1))


def cost_nll(logit: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Per-member Bernoulli NLL of the cost probability, averaged over the batch -> [N]."""
    return F.binary_cross_entropy_with_logits(logit, target.expand_as(logit), reduction="none").mean(-1)
