"""The batched ensemble: one program computes N independent members; soft log-variance bounds; training step."""
import torch
import torch.nn.functional as F

from gtr2l.models.ensemble import GaussianEnsemble, Normaliser, cost_nll, gaussian_nll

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
