"""The batched ensemble: one program computes N independent members; soft log-variance bounds; the training
loss (autograd on `training_loss` against the documented formulas, and the hand-derived fast path against
autograd)."""

import pytest
import torch
import torch.nn.functional as F

from gtr2l.models.ensemble import (
    GaussianEnsemble,
    Normaliser,
    cost_nll,
    gaussian_nll,
    hand_gradients,
    soft_bounded_variance,
    training_loss,
)

torch.set_num_threads(1)


def member_by_hand(ens: GaussianEnsemble, n: int, x: torch.Tensor):
    """Member n computed on its own with plain matmuls, to compare with the batched program."""
    h = x
    for layer in ens.hidden:
        h = F.silu(h @ layer.weight[n] + layer.bias[n, 0])
    out = h @ ens.head.weight[n] + ens.head.bias[n, 0]
    d = ens.out_dim
    lv = ens.max_logvar[0, 0] - F.softplus(ens.max_logvar[0, 0] - out[:, d : 2 * d])
    lv = ens.min_logvar[0, 0] + F.softplus(lv - ens.min_logvar[0, 0])
    return out[:, :d], lv, out[:, 2 * d]


def test_batched_members_equal_separate_networks_and_differ_from_each_other():
    torch.manual_seed(0)
    ens = GaussianEnsemble(4, 6, 3, (16, 8))
    assert ens.hidden[0].weight.shape == (4, 6, 16)  # weights [N, in, out]
    x = torch.randn(10, 6)
    mean, logvar, logit = ens(x)
    assert mean.shape == (4, 10, 3) and logvar.shape == (4, 10, 3) and logit.shape == (4, 10)
    for n in range(4):
        m, lv, lg = member_by_hand(ens, n, x)
        assert torch.allclose(mean[n], m, atol=1e-5) and torch.allclose(logvar[n], lv, atol=1e-5)
        assert torch.allclose(logit[n], lg, atol=1e-5)
    assert not torch.allclose(mean[0], mean[1])  # independent initialisation
    # a per-member input [N, B, in] gives each member its own rows
    xs = torch.randn(4, 10, 6)
    mean2, _, _ = ens(xs)
    assert torch.allclose(mean2[2], member_by_hand(ens, 2, xs[2])[0], atol=1e-5)


def test_log_variance_stays_inside_the_learned_soft_bounds():
    ens = GaussianEnsemble(2, 3, 2, (8,))
    with torch.no_grad():
        ens.head.weight.mul_(1000.0)  # huge raw outputs
    _, logvar, _ = ens(torch.randn(200, 3) * 10)
    # soft bounds: within softplus tails (e^-10.5) of the learned limits
    assert (logvar <= ens.max_logvar + 1e-3).all() and (logvar >= ens.min_logvar - 1e-3).all()
    assert logvar.max() > 0.4 and logvar.min() < -9.9  # the raw values really hit both bounds
    assert ens.bound_penalty().item() == (0.5 - (-10.0)) * 2


def test_nll_hand_values():
    mean, logvar, target = torch.zeros(1, 1, 1), torch.full((1, 1, 1), 0.0), torch.full((1, 1, 1), 2.0)
    assert gaussian_nll(mean, logvar, target).item() == 2.0  # 0.5 (4 / 1 + 0)
    p = torch.tensor([[0.0]])  # logit 0 = probability 0.5
    assert cost_nll(p, torch.tensor([[1.0]])).item() == torch.log(torch.tensor(2.0)).item()


def test_normaliser_round_trip_and_constant_feature():
    x = torch.tensor([[1.0, 5.0], [3.0, 5.0]])
    norm = Normaliser(2)
    norm.fit(x)
    z = norm(x)
    assert z[:, 0].tolist() == [-1.0, 1.0] and z[:, 1].tolist() == [0.0, 0.0]  # constant keeps unit scale
    assert torch.allclose(norm.inverse(z), x)


# --- the fast paths compute the documented functions -----------------------------------------------------------
def softplus_bounds(raw, max_lv, min_lv):
    """The PETS soft bounds as the module docstring writes them."""
    lv = max_lv - F.softplus(max_lv - raw)
    return min_lv + F.softplus(lv - min_lv)


def test_closed_form_variance_is_exp_of_the_softplus_bounds():
    raw = torch.linspace(-60.0, 60.0, 2001, dtype=torch.float64).reshape(1, -1, 1)
    for max_lv, min_lv in ((0.5, -10.0), (3.0, -2.0), (-1.0, -25.0)):
        mx, mn = torch.tensor(max_lv, dtype=torch.float64), torch.tensor(min_lv, dtype=torch.float64)
        expected = softplus_bounds(raw, mx, mn).exp()
        # rtol: F.softplus returns x itself above x = 20, e^-20 ≈ 2e-9 short of log(1 + e^x)
        assert torch.allclose(soft_bounded_variance(raw, mx, mn), expected, rtol=1e-8, atol=0)
        with torch.no_grad():  # the in-place branch
            assert torch.allclose(soft_bounded_variance(raw, mx, mn), expected, rtol=1e-8, atol=0)
    # far outside the bounds it settles on them instead of overflowing
    v = soft_bounded_variance(torch.tensor([-200.0, 200.0]), torch.tensor(0.5), torch.tensor(-10.0))
    assert torch.allclose(v.log(), torch.tensor([-10.0, 0.5]), atol=1e-4)


def test_variance_gradient_is_finite_for_extreme_raw_outputs():
    # An adversary's far-off inputs push raw outputs past where e^-raw overflows float32 (raw < -88); the
    # reciprocal form's gradient there was inf/inf = NaN and poisoned FNI-RL's actor update.
    raw = torch.tensor([-1000.0, -100.0, 0.0, 100.0, 1000.0], requires_grad=True)
    mx, mn = torch.tensor(0.5, requires_grad=True), torch.tensor(-10.0, requires_grad=True)
    soft_bounded_variance(raw, mx, mn).log().sum().backward()
    for t in (raw, mx, mn):
        assert torch.isfinite(t.grad).all()
    # d var / d raw = e^max·σ'(raw - max): 1/4 of e^max at raw = max, vanishing far outside the bounds
    assert raw.grad[0].item() == 0.0 and raw.grad[-1].item() == 0.0


def reference_loss(ens, x, y, c, cost_weight, bound_weight):
    """The training loss through autograd, with the softplus bounds and the public NLL functions."""
    h = x
    for layer in ens.hidden:
        h = F.silu(torch.baddbmm(layer.bias, h, layer.weight))
    out = torch.baddbmm(ens.head.bias, h, ens.head.weight)
    d = ens.out_dim
    logvar = softplus_bounds(out[..., d : 2 * d], ens.max_logvar, ens.min_logvar)
    return (
        gaussian_nll(out[..., :d], logvar, y) + cost_weight * cost_nll(out[..., 2 * d], c)
    ).sum() + bound_weight * ens.bound_penalty()


def hand_step(ens, x, y, c, cost_weight, bound_weight):
    """The fast path on one ensemble: forward, hand-derived loss gradient, backward; gradients set as .grad."""
    out, inputs, slopes = ens.forward_train(x)
    loss, delta = hand_gradients([ens], out.unsqueeze(0), y, c, cost_weight, bound_weight)
    ens.backward_layers(delta[0], inputs, slopes)
    return loss


def small_double_ensemble(hidden):
    ens = GaussianEnsemble(3, 6, 4, hidden).double()
    with torch.no_grad():  # bounds the raw outputs really reach
        ens.max_logvar.copy_(torch.tensor([0.5, -0.5, 1.0, 0.0]).reshape(1, 1, 4))
        ens.min_logvar.copy_(torch.tensor([-1.0, -2.0, -0.5, -3.0]).reshape(1, 1, 4))
    x, y = torch.randn(3, 10, 6, dtype=torch.float64) * 2, torch.randn(3, 10, 4, dtype=torch.float64)
    c = (torch.rand(3, 10) < 0.3).double()
    return ens, x, y, c


def test_training_loss_through_autograd_is_the_documented_loss():
    """The default path: autograd on training_loss(forward) gives the documented loss and its gradients."""
    torch.manual_seed(0)
    ens, x, y, c = small_double_ensemble((16, 8))
    ref = reference_loss(ens, x, y, c, 0.7, 0.01)
    ref.backward()
    expected = {name: p.grad.clone() for name, p in ens.named_parameters()}
    ens.zero_grad()
    loss = training_loss([ens], [ens(x)], y, c, 0.7, 0.01)
    loss.backward()
    assert loss.item() == pytest.approx(ref.item(), rel=1e-12)
    for name, p in ens.named_parameters():
        assert torch.allclose(p.grad, expected[name], rtol=1e-9, atol=1e-14), name


def test_hand_written_gradients_equal_autograd():
    torch.manual_seed(0)
    for hidden in ((16, 8), (8,), ()):
        ens, x, y, c = small_double_ensemble(hidden)
        ref = reference_loss(ens, x, y, c, 0.7, 0.01)
        ref.backward()
        expected = {name: p.grad.clone() for name, p in ens.named_parameters()}
        for _ in range(2):  # the second call overwrites .grad, it does not add to it
            loss = hand_step(ens, x, y, c, 0.7, 0.01)
            assert loss.item() == pytest.approx(ref.item(), rel=1e-12)
            for name, p in ens.named_parameters():
                assert torch.allclose(p.grad, expected[name], rtol=1e-9, atol=1e-14), (hidden, name)


def test_predict_without_variance_and_without_a_graph_gives_the_same_outputs():
    torch.manual_seed(0)
    ens = GaussianEnsemble(4, 6, 3, (16, 8))
    x = torch.randn(10, 6)
    mean, logvar, logit = ens(x)
    with torch.no_grad():  # in-place activations
        m2, var2, lg2 = ens.predict(x)
        m3, none, lg3 = ens.predict(x, variance=False)
    assert none is None and torch.equal(m2, m3) and torch.equal(lg2, lg3)
    assert torch.allclose(m2, mean) and torch.allclose(lg2, logit) and torch.allclose(var2, logvar.exp())
