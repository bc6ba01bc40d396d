"""A batched ensemble of diagonal-Gaussian networks (paper Eq. 1-3), one tensor program for all N members.

Every weight is shaped [N, in, out] and every activation [N, B, features], so one `torch.baddbmm` per layer
computes all members at once (no Python loop over members). Each member outputs, for an input (s, a, ...):
  mean and log-variance of the standardised state change Δs (diagonal Gaussian), and
  one logit of the cost, trained as the probability of a collision or violation (Bernoulli NLL = BCE).
The log-variance is kept inside learned soft bounds (PETS, Chua et al. 2018):
  logvar = max_lv - softplus(max_lv - raw);  logvar = min_lv + softplus(logvar - min_lv),
with (max_lv - min_lv) penalised in the loss so the bounds stay tight around the data.
Taking exp of both lines (softplus(z) = log(1 + e^z)) gives the same variance in closed form,
  exp(logvar) = e^min_lv + 1 / (e^-max_lv + e^-raw) = e^min_lv + e^max_lv · σ(raw - max_lv),
which is what we compute, in the sigmoid form: element-wise ops in place of two softplus, with finite values
and gradients for any raw output (the reciprocal form's gradient is inf/inf = NaN once e^-raw overflows,
which an adversary's far-off inputs reach). Tests: the closed form equals exp of the softplus lines, and its
gradient stays finite for extreme raw outputs (tests/models/test_model_ensemble.py).

Training: `training_loss` is the one definition of the loss, and autograd differentiates it (the default).
`forward_train`, `hand_gradients` and `backward_layers` are an opt-in fast path
(WorldModelConfig.hand_gradients): the same forward pass, the loss's gradient derived by hand, and the
backward pass, with no autograd graph. A change to the loss must be derived again there or the fast path left
off; tests compare the fast path's gradients and Adam steps with autograd on `training_loss`. Its speed is
measured in benchmarks/results/world_model.md.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn


class Normaliser(nn.Module):
    """Standardises features with a mean and std fitted from data (buffers, so they are saved)."""

    mean: torch.Tensor  # (buffers)
    std: torch.Tensor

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


def soft_bounded_variance(raw: torch.Tensor, max_logvar: torch.Tensor, min_logvar: torch.Tensor) -> torch.Tensor:
    """exp(logvar) of the soft bounds (module docstring): e^min_lv + e^max_lv · σ(raw - max_lv)."""
    if torch.is_grad_enabled():
        return torch.sigmoid(raw - max_logvar).mul(torch.exp(max_logvar)).add(torch.exp(min_logvar))
    # no graph to keep: one buffer, updated in place
    return torch.sub(raw, max_logvar).sigmoid_().mul_(torch.exp(max_logvar)).add_(torch.exp(min_logvar))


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

    def _head_output(self, x: torch.Tensor) -> torch.Tensor:
        """[N, B, 2·out + 1] raw head output (SiLU hidden layers; in place when no graph is recorded)."""
        h = x
        for layer in self.hidden:
            h = F.silu(layer(h), inplace=not torch.is_grad_enabled())
        return self.head(h)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """x [B, in] (shared) or [N, B, in] -> mean [N, B, out], logvar [N, B, out], cost logit [N, B]."""
        mean, var, logit = self.predict(x)
        return mean, var.log(), logit

    def predict(self, x: torch.Tensor, variance: bool = True):
        """Like `forward` with the variance exp(logvar) instead of logvar, or None when not asked for
        (a lower K level feeds only its mean and cost to the next one)."""
        out = self._head_output(x)
        d = self.out_dim
        mean, logit = out[..., :d], out[..., 2 * d]
        var = soft_bounded_variance(out[..., d : 2 * d], self.max_logvar, self.min_logvar) if variance else None
        return mean, var, logit

    def bound_penalty(self) -> torch.Tensor:
        return (self.max_logvar - self.min_logvar).sum()

    @torch.no_grad()
    def forward_train(self, x: torch.Tensor) -> tuple[torch.Tensor, list[torch.Tensor], list[torch.Tensor]]:
        """x [N, B, in] -> head output [N, B, 2·out + 1], with what `backward_layers` reads: the input of
        every layer and silu'(z) of every hidden layer (formed now, while z and σ(z) are in cache)."""
        inputs, slopes = [x], []
        h = x
        for layer in self.hidden:
            z = layer(h)
            gate = torch.sigmoid(z)
            h = z.mul_(gate)  # silu(z) = z·σ(z)
            slopes.append(torch.addcmul(h, h, gate, value=-1.0).add_(gate))  # silu'(z) = σ(z) + silu(z)·(1 - σ(z))
            inputs.append(h)
        return self.head(h), inputs, slopes

    @torch.no_grad()
    def backward_layers(self, delta: torch.Tensor, inputs: list[torch.Tensor], slopes: list[torch.Tensor]) -> None:
        """δ = ∂L/∂(head output) [N, B, 2·out + 1] -> every layer's weight and bias gradient, set as `.grad`:
        ∂W = hᵀ·δ, ∂b = Σ_rows δ, δ_below = (δ·Wᵀ)·silu'(z)."""
        layers = [*self.hidden, self.head]
        for i in range(len(layers) - 1, -1, -1):
            layer = layers[i]
            layer.weight.grad = torch.bmm(inputs[i].transpose(1, 2), delta)
            layer.bias.grad = delta.sum(1, keepdim=True)
            if i:
                delta = torch.bmm(delta, layer.weight.transpose(1, 2)).mul_(slopes[i - 1])


def member_nll(
    mean: torch.Tensor, logvar: torch.Tensor, logit: torch.Tensor, y: torch.Tensor, c: torch.Tensor, cost_weight: float
) -> torch.Tensor:
    """Each member's NLL of (Δs, c): Gaussian NLL + cost_weight·Bernoulli NLL, batch means -> [N]."""
    return gaussian_nll(mean, logvar, y) + cost_weight * cost_nll(logit, c)


def training_loss(
    ensembles, outputs, y: torch.Tensor, c: torch.Tensor, cost_weight: float, bound_weight: float
) -> torch.Tensor:
    """The training loss of K ensembles: Σ_k Σ_n member_nll + bound_weight·Σ_k bound_penalty.

    outputs: each ensemble's (mean, logvar, logit) for its rows; y [N, B, D] standardised targets, c [N, B]
    (or [B]) in [0, 1]. This is the one definition; autograd differentiates it unless the hand-derived fast
    path (`hand_gradients`) is switched on.
    """
    return sum(
        member_nll(mean, logvar, logit, y, c, cost_weight).sum() + bound_weight * ens.bound_penalty()
        for ens, (mean, logvar, logit) in zip(ensembles, outputs)
    )


@torch.no_grad()
def hand_gradients(
    ensembles: list[GaussianEnsemble],
    out: torch.Tensor,
    y: torch.Tensor,
    c: torch.Tensor,
    cost_weight: float,
    bound_weight: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """`training_loss` of K ensembles with the same output size, and its gradient derived by hand (fast path).

    out [K, N, B, 2D+1]: the head outputs of the K ensembles (one tensor program for all of them); y, c as
    for `training_loss`. Sets the log-variance bounds' gradients as `.grad` and returns (loss,
    ∂L/∂out [K, N, B, 2D+1]) for `backward_layers`. The loss value is formed from the same intermediates
    rather than by calling `training_loss` again (timed in benchmarks/results/world_model.md); tests hold
    both the value and the gradient to `training_loss` through autograd.

    With v = e^min + u, u = 1 / (e^-max + e^-raw), logvar = log v, q = (mean - y) / v,
    w = (mean - y)·q, g = ∂L/∂logvar = (1 - w) / 2M (M = B·D), r = u / v, s = e^-max·u = σ(raw - max)
    (computed as σ, and u as e^max·s, so that no exponential of raw can overflow):
      ∂L/∂mean = q / M,  ∂L/∂raw = g·r·(1 - s),  ∂L/∂max = Σ g·r·s + bound_weight,
      ∂L/∂min = Σ g·(1 - r) - bound_weight,  ∂L/∂logit = cost_weight·(σ(logit) - c) / B.
    """
    d, b = ensembles[0].out_dim, out.shape[-2]
    m = b * d
    max_lv = torch.stack([e.max_logvar for e in ensembles])  # [K, 1, 1, D]
    min_lv = torch.stack([e.min_logvar for e in ensembles])
    mean, raw, logit = out[..., :d], out[..., d : 2 * d], out[..., 2 * d]
    s = torch.sub(raw, max_lv).sigmoid_()  # σ(raw - max), finite for any raw
    u = s * torch.exp(max_lv)
    v = u + torch.exp(min_lv)
    err = mean - y
    q = err / v
    w = err.mul_(q)
    c = c.expand_as(logit)
    loss = (
        (0.5 / m) * (w.sum() + v.log().sum())
        + (cost_weight / b) * F.binary_cross_entropy_with_logits(logit, c, reduction="sum")
        + bound_weight * (max_lv - min_lv).sum()
    )

    g = w.sub_(1.0).mul_(-0.5 / m)  # ∂L/∂logvar
    r = u.div_(v)
    g_r = g * r
    g_rs = g_r * s
    g_max = g_rs.sum((1, 2), keepdim=True).add_(bound_weight)
    g_min = g.sub_(g_r).sum((1, 2), keepdim=True).sub_(bound_weight)
    for k, ens in enumerate(ensembles):
        ens.max_logvar.grad, ens.min_logvar.grad = g_max[k], g_min[k]
    delta = torch.empty_like(out)
    torch.mul(q, 1.0 / m, out=delta[..., :d])
    torch.sub(g_r, g_rs, out=delta[..., d : 2 * d])
    torch.sub(torch.sigmoid(logit), c, out=delta[..., 2 * d]).mul_(cost_weight / b)
    return loss, delta


def gaussian_nll(mean: torch.Tensor, logvar: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Per-member Gaussian NLL (Eq. 3) without the constant, averaged over batch and dims -> [N]."""
    return (0.5 * ((mean - target) ** 2 * torch.exp(-logvar) + logvar)).mean(dim=(-2, -1))


def cost_nll(logit: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Per-member Bernoulli NLL of the cost probability, averaged over the batch -> [N]."""
    return F.binary_cross_entropy_with_logits(logit, target.expand_as(logit), reduction="none").mean(-1)
