"""Every constant of the GTR2L world model (paper §III-B/C, DESIGN.md §5) in one documented dataclass."""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Any


@dataclass
class WorldModelConfig:
    """Sizes, learning rates and the paper's constants. Defaults are ours where the paper gives none."""

    # --- ensemble (Eq. 1-3) -------------------------------------------------------------------------------
    ensemble_size: int = 5
    """N, Gaussian members per reasoning level."""
    levels: int = 2
    """Number of reasoning levels (level 0 .. levels-1); the paper's K = 2 means levels 0 and 1 here."""
    hidden: tuple[int, ...] = (128, 128)
    """Hidden layer widths of every member (SiLU activations); sized for ~30-feature states on a CPU."""
    lr: float = 1e-3
    """World-model learning rate l_w (paper Table I)."""
    weight_decay: float = 2.5e-5
    """L2 penalty on member weights (Adam weight_decay)."""
    batch_size: int = 128
    """Transitions per member per gradient step (paper Table I)."""
    cost_weight: float = 1.0
    """Weight of the cost head's Bernoulli NLL (BCE) beside the Gaussian NLL of the state change."""
    logvar_bound_weight: float = 0.01
    """Weight of the PETS penalty (max_logvar - min_logvar) that keeps the learned soft bounds tight."""
    holdout_fraction: float = 0.2
    """Share of the data held out for early stopping."""
    holdout_max: int = 5000
    """At most this many held-out transitions."""
    max_epochs: int = 50
    """Most passes over the (bootstrapped) training split per `fit` call."""
    patience: int = 5
    """Stop after this many epochs without a 1% relative improvement of the held-out NLL."""
    hand_gradients: bool = False
    """True: training takes the gradient of ensemble.training_loss from the hand-derived fast path
    (ensemble.hand_gradients, tested equal to autograd's; timed in benchmarks/results/world_model.md) instead of
    autograd. A change to the loss must then be derived again by hand, so research code leaves it off."""

    # --- risk (Eq. 7-10, 12-13) ---------------------------------------------------------------------------
    beta: float = 0.9
    """β in f = β·ĉ + (1-β)·σ̂ (paper Table I)."""
    u1: float = 1.0
    """Maximum uncertainty amplification κ (Eq. 10)."""
    kappa_speed_ref: float = 10.0
    """Speed difference (m/s) per unit of κ/u1: κ = min(u1·max|Δv|/kappa_speed_ref, u1). 1.0 is the paper's
    literal formula with speeds in m/s (κ saturates at 1 m/s); 10 m/s makes κ grow over typical traffic."""
    sigma_ref: float = 1.0
    """σ̂ = tanh(κ·σ_tot / sigma_ref), σ_tot in standardised state-change units (1 = the data's own spread)."""
    obstacle_range: float = 0.99
    """A sector counts as occupied (an obstacle, a 'nearby' user) when its distance is below this fraction of
    the sensor range; an empty sector reads exactly the full range."""
    kappa_floor: float = 0.0
    """κ is at least this whenever a road user is present (0 = the paper's Eq. 10 as written, where two cars at
    the same speed, however close, give κ = 0 and so σ̂ = 0). Measured in benchmarks/results/risk_quality.md."""
    risk_levels: str = "all"
    """Which components the mixture of Eq. 8/13 pools: "all" = every member of every reasoning level (K·N
    components: Eq. 8's σ²_e = Var(μ^k_n) over n and k, and ĉ the mean over all of them, as §III-B says the
    integrated risk combines all levels); "top" = the top level's N members only (the reading before)."""

    # --- adaptive horizon (Eq. 11) ------------------------------------------------------------------------
    adaptive_horizon: bool = True
    """False: every rollout runs m_base steps (ablation w/o AH)."""
    u2: float = 4.0
    """Horizon sensitivity to σ̂: m* = ⌊clip(-u2·σ̂ + m_base, m_min, m_max)⌋; σ̂ = 1 gives m_min here."""
    m_base: float = 5.0
    """Nominal horizon (steps)."""
    m_min: int = 1
    """Shortest horizon."""
    m_max: int = 5
    """Longest horizon (pads the imagination tensors)."""
    warning_steps: int | None = None
    """Steps of the held-action path that the app's overlay, the test-time shield and the risk benchmark score
    (WorldModel.lookahead). None: m* of Eq. 11, as the paper's lookahead. An int: that many steps always.
    Measured (benchmarks/results/risk_quality.md): Eq. 11 shortens the path where σ̂ is high, which is right
    before a collision (S5: m* = 1 at the last decision step before 9 of 16 collisions), so the warning fades
    exactly when it is needed. Imagination in training always uses m*."""
    imagine_sample: bool = True
    """Imagined next states are drawn from the ensemble mixture (Eq. 13); False uses its mean."""
    stop_on_cost: float | None = 0.5
    """An imagined trajectory ends after a step whose predicted cost exceeds this (unsafe = absorbing)."""

    # --- K-level reasoning (Eq. 4-6) ----------------------------------------------------------------------
    game_reasoning: bool = True
    """False: level 0 alone (ablation w/o GR)."""

    # --- reachability / barrier (Eq. 14-16) ---------------------------------------------------------------
    reachability: bool = True
    """False: distances are never adjusted (ablation w/o RC)."""
    u3: float = 10.0
    """Metres of margin per unit of b·σ̂·|N(0,1)| (Eq. 15)."""
    barrier_hidden: tuple[int, ...] = (64, 64)
    """Hidden widths of the barrier policy B_ψ."""
    barrier_lr: float = 1e-3
    """Barrier learning rate l_b (paper Table I)."""
    barrier_reach_weight: float = 1.0
    """w in the barrier loss f·(1-b)² + w·(1-f)·b² (see barrier.py); its optimum is b* = f / (f + w(1-f))."""

    def __post_init__(self) -> None:
        problems = []
        if self.ensemble_size < 1 or self.levels < 1 or self.batch_size < 1:
            problems.append("ensemble_size, levels and batch_size must be at least 1")
        if not 0.0 <= self.beta <= 1.0:
            problems.append(f"beta must be in [0, 1], got {self.beta}")
        if not 1 <= self.m_min <= self.m_max:
            problems.append(f"need 1 <= m_min <= m_max, got m_min={self.m_min}, m_max={self.m_max}")
        if not 0.0 <= self.holdout_fraction < 1.0:
            problems.append(f"holdout_fraction must be in [0, 1), got {self.holdout_fraction}")
        if self.warning_steps is not None and self.warning_steps < 1:
            problems.append(f"warning_steps must be None or at least 1, got {self.warning_steps}")
        if self.risk_levels not in ("all", "top"):
            problems.append(f"risk_levels must be 'all' or 'top', got {self.risk_levels!r}")
        if not 0.0 <= self.kappa_floor <= max(self.u1, 0.0):
            problems.append(f"kappa_floor must be in [0, u1], got {self.kappa_floor}")
        if (
            min(self.u1, self.u2, self.u3, self.kappa_speed_ref, self.sigma_ref) < 0
            or self.kappa_speed_ref == 0
            or self.sigma_ref == 0
        ):
            problems.append("u1, u2, u3 must be >= 0 and kappa_speed_ref, sigma_ref > 0")
        if problems:
            raise ValueError("WorldModelConfig: " + "; ".join(problems))

    @property
    def n_levels(self) -> int:
        """Levels actually built: 1 without game reasoning."""
        return max(1, self.levels) if self.game_reasoning else 1

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "WorldModelConfig":
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"unknown WorldModelConfig fields {unknown}")
        values = dict(data)
        for name in ("hidden", "barrier_hidden"):
            if name in values:
                values[name] = tuple(int(v) for v in values[name])
        return cls(**values)
