"""GTR2L world model (paper §III-B/C): batched Gaussian ensembles, K-level reasoning, risk, horizon, barrier.

Simulator-independent: it sees observation vectors and actions only, plus a `StateSemantics` saying where
the distance and speed features live.

    from gtr2l.models import WorldModelConfig, WorldModel, Barrier, StateSemantics
    sem = StateSemantics.from_layout(env.layout)     # ObservationLayout -> indices and scales
    cfg = WorldModelConfig()                          # every constant, documented per field (config.py)
    wm = WorldModel(obs_dim, act_dim, sem, cfg)       # torch nn.Module
    stats = wm.fit(obs, act, next_obs, cost, max_updates=None)
        # numpy or tensors; refits normalisers; trains all levels; early stopping on a held-out split;
        # stats: epochs, updates, n_train, n_holdout, train_nll/holdout_nll/holdout_mse (lists, one per level)
    pred = wm.predict(obs, act, level=None)           # Prediction, tensors with batch dim B:
        # next_obs [B,D] (mixture mean, top level), next_obs_sample [B,D] (random member + its noise),
        # cost [B] (probability in [0,1]), aleatoric_var / epistemic_var [B] (standardised Δs units, mean
        # over dims), aleatoric_var_obs / epistemic_var_obs [B,D] (obs units), kappa [B], sigma_hat [B] in
        # [0,1), risk [B] = f. Differentiable in obs and act (not wrapped in no_grad).
    r = wm.risk(obs, act)    # RiskEstimate(f, cost, sigma_hat, aleatoric, epistemic, m_star), each [B]
    img = wm.imagine(start_obs, policy, barrier=None, grad=False)
        # policy: obs tensor [B,D] -> action tensor [B,A]. Each start runs its own m* steps (Eq. 11).
        # Imagination: obs/act/cost/next_obs/risk/barrier/done/valid padded [M, B, ...] (M = max m*, step
        # major) + m_star [B]; img.flat() -> dict of the valid transitions [T, ...]; img.final_risk() -> [B]
        # f(s^m, a^m) at each start's last valid step. Rollouts end early after a step with ĉ > stop_on_cost.
    barrier = Barrier(obs_dim, sem, cfg)
    b = barrier(obs)                                   # [B] in [0, 1]
    adjusted = barrier.adjust(next_obs, b, sigma_hat)  # Eq. 14-15 on present users' distances, >= 0 m
    barrier.update(obs, act, wm)                       # one Adam step of f·(1-b)² + w·(1-f)·b² (barrier.py),
        # f = wm.risk(obs, act).f as a fixed target; barrier.loss(obs, f) gives the same loss for your own step
    wm.save(path); WorldModel.load(path)               # one file, torch.load(weights_only=True);
        # a missing/foreign/corrupt file raises gtr2l.errors.UserError

Choices where the paper is silent (each documented where it lives):
- cost head: a Bernoulli logit trained with BCE on min(c, 1), so ĉ is the probability of a collision or
  violation (ensemble.py); the state change Δs is a diagonal Gaussian with PETS soft log-variance bounds.
- level k member n reads member n of level k-1 (its mean Δs and 2ĉ-1), detached while training (world_model.py).
- σ²_a, σ²_e: over the members of every level (Eq. 8, risk_levels="all"; "top" = the top level's only),
  standardised Δs units, averaged over dims; Eq. 13 read as the uniform mixture, whose variance is exactly
  σ²_a + σ²_e (risk.py). κ uses users present in range only (kappa_floor optional); Δv in units of
  kappa_speed_ref m/s. σ̂ = tanh(κ·σ_tot / sigma_ref) maps to [0, 1).
- la = wm.lookahead(obs, act): the action held for m* steps (or warning_steps), mixture mean, no barrier:
  la.path_probability() = 1 − Π(1 − ĉ_t) (what the app shows and the shield scores), la.final_risk() =
  f(s^m, a^m) (Eq. 12), la.cumulative() per step. RiskCalibration (calibration.py) maps the path probability
  to P(collision within 2 s), fitted on validation episodes by `main.py risk-quality`. lookahead(..., steps=k)
  runs k steps whatever σ̂ (the warning reading; training keeps Eq. 11), policy=π takes over after the first
  action. FastLookahead (lookahead_fast.py) is the same rollout in numpy for the app, tested against it.
- m* is computed once per start state from σ̂(s⁰, π(s⁰)); an imagined step with ĉ > stop_on_cost ends it.
- barrier objective f·(1-b)² + w·(1-f)·b² with optimum b* = f / (f + w(1-f)) (barrier.py).
- `levels` counts levels: the paper's K = 2 is levels 0 and 1.

Lower-level pieces: `gtr2l.models.risk` (Eq. 7-13 as tensor functions), `gtr2l.models.ensemble`
(GaussianEnsemble with [N, in, out] weights, Normaliser), `WorldModel.update_step` (one batched step).
Ablations: config.game_reasoning=False (level 0 only), adaptive_horizon=False (m_base), reachability=False
(no distance adjustment).
"""

from gtr2l.models.barrier import Barrier
from gtr2l.models.config import WorldModelConfig
from gtr2l.models.semantics import StateSemantics
from gtr2l.models.world_model import Imagination, Lookahead, Prediction, RiskEstimate, WorldModel

__all__ = [
    "Barrier",
    "Imagination",
    "Lookahead",
    "Prediction",
    "RiskEstimate",
    "StateSemantics",
    "WorldModel",
    "WorldModelConfig",
]
