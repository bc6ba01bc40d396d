"""The barrier policy B_ψ(s) -> b ∈ [0, 1] and barrier-guided reachability (paper Eq. 14-16).

Adjustment (Eq. 14-15): for every road user present in the state (distance below `obstacle_range` of the
sensor range), the predicted distance shrinks by b̄ = b·σ̂·|ε|·u3 metres, ε ~ N(0, 1), and never goes below
0 m. Empty sectors (the fixed "far" value) are left alone. The adjustment works in metres through the
StateSemantics scale, then writes the normalised feature back.

Objective. The paper's L = E[f(s, a)] is minimised by b ≡ 0 (tightening only ever raises the imagined risk),
so we state the trade-off it stands for explicitly. Per state, with f = f(s, a) from the world model
(no gradient into the model):
    L_bar(ψ) = E_{s ~ D ∪ D'} [ f·(1 - b)²  +  w·(1 - f)·b² ]
The first term is the risk left unguarded (pushes b up where f is high), the second the reachability lost by
a needless margin (pushes b down where f is low), w = `barrier_reach_weight`. Its minimiser is
    b*(s) = E[f|s] / (E[f|s] + w·(1 - E[f|s])),
which rises monotonically with risk, is 0 only where the model sees no risk at all, and must be learned
from states alone (B_ψ sees s, not the action), so it generalises across states.
"""

from __future__ import annotations

import torch
from torch import nn

from gtr2l.models.config import WorldModelConfig
from gtr2l.models.semantics import StateSemantics


class Barrier(nn.Module):
    """MLP s -> b ∈ [0, 1] with its own Adam optimiser (lr = config.barrier_lr)."""

    def __init__(self, obs_dim: int, semantics: StateSemantics | None = None, config: WorldModelConfig | None = None):
        super().__init__()
        self.semantics = semantics if semantics is not None else StateSemantics()
        self.semantics.check(obs_dim)
        self.config = config if config is not None else WorldModelConfig()
        widths = [obs_dim, *self.config.barrier_hidden]
        layers: list[nn.Module] = []
        for a, b in zip(widths[:-1], widths[1:]):
            layers += [nn.Linear(a, b), nn.SiLU()]
        self.net = nn.Sequential(*layers, nn.Linear(widths[-1], 1))
        self.optimizer = torch.optim.Adam(self.parameters(), lr=self.config.barrier_lr)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """[B, D] -> b [B] in [0, 1]."""
        return torch.sigmoid(self.net(torch.as_tensor(obs, dtype=torch.float32))).squeeze(-1)

    def margin(self, b: torch.Tensor, sigma_hat: torch.Tensor, noise: torch.Tensor | None = None) -> torch.Tensor:
        """Eq. 15: b̄ = b·σ̂·|ε|·u3 metres, [B]; `noise` (ε) is drawn from N(0, 1) when not given."""
        eps = torch.randn_like(b) if noise is None else noise
        return b * sigma_hat * eps.abs() * self.config.u3

    def adjust(
        self, next_obs: torch.Tensor, b: torch.Tensor, sigma_hat: torch.Tensor, noise: torch.Tensor | None = None
    ) -> torch.Tensor:
        """Eq. 14: shrink each present road user's distance by b̄, floored at 0 m; a new tensor [B, D]."""
        sem = self.semantics
        if not self.config.reachability or not sem.distance_indices:
            return next_obs
        idx = sem.distance_index
        dist = next_obs[..., idx]
        # d <-> (d + 1) / 2 · range metres: m - b̄ floored at 0 m is d - 2·b̄ / range floored at -1
        shift = self.margin(b, sigma_hat, noise).unsqueeze(-1) * (2.0 / sem.sensor_range)
        shrunk = torch.clamp(dist - shift, min=-1.0)
        adjusted = next_obs.clone()
        adjusted[..., idx] = torch.where(sem.present(dist, self.config.obstacle_range), shrunk, dist)
        return adjusted

    def loss(self, obs: torch.Tensor, risk: torch.Tensor) -> torch.Tensor:
        """f·(1-b)² + w·(1-f)·b², averaged over the batch (see the module docstring); risk f is a target."""
        b = self(obs)
        f = risk.detach().clamp(0.0, 1.0)
        return (f * (1.0 - b) ** 2 + self.config.barrier_reach_weight * (1.0 - f) * b**2).mean()

    def update(self, obs, act, world_model) -> dict[str, float]:
        """One gradient step on states from D ∪ D' with their actions; returns the loss and mean b."""
        obs = torch.as_tensor(obs, dtype=torch.float32)
        with torch.no_grad():
            f = world_model.risk(obs, torch.as_tensor(act, dtype=torch.float32)).f
        loss = self.loss(obs, f)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.optimizer.step()
        with torch.no_grad():
            b_mean = float(self(obs).mean())
        return {"barrier_loss": float(loss.detach()), "barrier_b_mean": b_mean, "risk_mean": float(f.mean())}
