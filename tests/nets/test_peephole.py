import numpy as np
import pytest
import torch

from pipeline.nets.losses import binding_loss, kl_divergence, masked_mse
from pipeline.nets.peephole import PeepholeLSTM, PeepholeLSTMCell, reverse_steps, row_segments

pytestmark = pytest.mark.versions  # run again on Python 3.12 beside LeRobot (.ci/run)


def _sigmoid(x):
    return 1 / (1 + np.exp(-x))


def test_cell_matches_a_hand_computation_of_the_tensorflow_equations():
    torch.manual_seed(0)
    cell = PeepholeLSTMCell(2, 3, forget_bias=0.8)
    with torch.no_grad():
        cell.bias.uniform_(-0.5, 0.5)
        cell.peephole.uniform_(-0.5, 0.5)
    x, h, c = torch.randn(1, 1, 2), torch.randn(1, 1, 3), torch.randn(1, 1, 3)
    h_new, c_new = cell(x, (h, c))
    W, b, p = cell.weight.detach()[0].numpy(), cell.bias.detach()[0].numpy(), cell.peephole.detach()[0].numpy()
    x, h, c = x[0], h[0], c[0]
    h_new, c_new = h_new[0], c_new[0]
    z = np.concatenate([x.numpy(), h.numpy()], 1) @ W + b
    i, j, f, o = np.split(z, 4, axis=1)
    c_prev = c.numpy()
    i = _sigmoid(i + p[0] * c_prev)  # input gate peeps at c(t-1)
    f = _sigmoid(f + p[1] * c_prev + 0.8)  # forget gate peeps at c(t-1), plus the forget bias
    c_expected = f * c_prev + i * np.tanh(j)
    o = _sigmoid(o + p[2] * c_expected)  # output gate peeps at c(t)
    np.testing.assert_allclose(c_new.detach().numpy(), c_expected, rtol=1e-5)
    np.testing.assert_allclose(h_new.detach().numpy(), o * np.tanh(c_expected), rtol=1e-5)


def test_forget_bias_and_standard_cell_option():
    cell = PeepholeLSTMCell(1, 2, forget_bias=0.8, peepholes=False)
    assert cell.peephole is None
    with torch.no_grad():
        cell.weight.zero_()
    c = torch.ones(1, 1, 2)
    _, c_new = cell(torch.zeros(1, 1, 1), (torch.zeros(1, 1, 2), c))
    torch.testing.assert_close(c_new, torch.sigmoid(torch.tensor(0.8)).expand(1, 1, 2))  # i * tanh(0) = 0


def test_padding_never_leaks_into_states_outputs_or_gradients():
    torch.manual_seed(1)
    lstm = PeepholeLSTM(4, 5, layers=2)
    short = torch.randn(1, 1, 3, 4)
    out_short, state_short = lstm(short)
    padded = torch.cat([short, torch.randn(1, 1, 2, 4)], 2).requires_grad_()
    batch = torch.cat([padded, torch.randn(1, 1, 5, 4)], 1)  # batched with a full-length sequence
    mask = torch.tensor([[[1, 1, 1, 0, 0], [1, 1, 1, 1, 1]]])
    out, state = lstm(batch, mask)
    torch.testing.assert_close(out[0, 0, :3], out_short[0, 0])
    assert torch.all(out[0, 0, 3:] == 0)
    for (h, c), (h_short, c_short) in zip(state, state_short, strict=True):
        torch.testing.assert_close(h[:, :1], h_short)
        torch.testing.assert_close(c[:, :1], c_short)
    state[-1][0][0, 0].sum().backward()
    assert torch.all(padded.grad[0, 0, 3:] == 0) and torch.any(padded.grad[0, 0, :3] != 0)


def test_ensemble_members_are_independent_models():
    torch.manual_seed(2)
    ensemble = PeepholeLSTM(4, 5, layers=2, members=3)
    x = torch.randn(3, 2, 6, 4)
    out, _ = ensemble(x)
    single = PeepholeLSTM(4, 5, layers=2, members=1)
    with torch.no_grad():
        for cell, source in zip(single.cells, ensemble.cells, strict=True):
            cell.weight.copy_(source.weight[1:2]), cell.bias.copy_(source.bias[1:2]), cell.peephole.copy_(source.peephole[1:2])
    alone, _ = single(x[1:2])
    torch.testing.assert_close(out[1:2], alone)
    out[0].sum().backward()  # member 0's output depends on member 0's weights only
    assert ensemble.cells[0].weight.grad[1:].abs().sum() == 0 and ensemble.cells[0].weight.grad[0].abs().sum() > 0


def test_masked_mse_ignores_padded_steps():
    prediction, target = torch.zeros(2, 4, 3), torch.ones(2, 4, 3)
    target[0, 2:] = 100.0  # padding garbage
    mask = torch.tensor([[1, 1, 0, 0], [1, 1, 1, 1]])
    assert masked_mse(prediction, target, mask).item() == 1.0
    members = masked_mse(torch.stack([prediction, prediction + 1]), torch.stack([target, target]), torch.stack([mask] * 2))
    torch.testing.assert_close(members, torch.tensor([1.0, 0.0]))  # one value per ensemble member


def test_kl_of_the_prior_is_zero():
    assert kl_divergence(torch.zeros(3, 5), torch.zeros(3, 5)).item() == 0.0
    assert kl_divergence(torch.ones(1, 2), torch.zeros(1, 2)).item() == 1.0  # 0.5 * (1 + 1) summed


def test_binding_loss_by_hand():
    language = torch.tensor([[0.0, 0.0], [3.0, 0.0]])
    action = torch.tensor([[0.0, 0.5], [3.0, 0.0]])
    # paired distances 0.5 and 0; unpaired d(l0, a1) = 3, d(l1, a0) = sqrt(9.25) ~ 3.04: all hinges 0.
    torch.testing.assert_close(binding_loss(language, action), torch.tensor(0.25))
    close = torch.tensor([[0.0, 0.0], [0.2, 0.0]])
    # paired 0 and 0, unpaired 0.2: each hinge is 1 + 0 - 0.2 = 0.8.
    torch.testing.assert_close(binding_loss(close, close.clone()), torch.tensor(1.6))
    both = binding_loss(torch.stack([language, close]), torch.stack([action, close.clone()]))
    torch.testing.assert_close(both, torch.tensor([0.25, 1.6]))  # per ensemble member


def test_reverse_steps_reverses_each_row_over_its_own_valid_steps():
    x = torch.arange(8.0).view(1, 2, 4, 1)
    mask = torch.tensor([[[True, True, True, False], [True, True, True, True]]])
    assert reverse_steps(x, mask)[0, :, :, 0].tolist() == [[2.0, 1.0, 0.0, 3.0], [7.0, 6.0, 5.0, 4.0]]
    assert reverse_steps(x)[0, 0, :, 0].tolist() == [3.0, 2.0, 1.0, 0.0]
    assert torch.equal(reverse_steps(reverse_steps(x, mask), mask), x)


def _prefix_mask(lengths: list[list[int]], steps: int) -> torch.Tensor:
    return torch.arange(steps) < torch.tensor(lengths).unsqueeze(-1)


def test_row_segments_stop_computing_ended_rows_of_a_batch_sorted_longest_first():
    # two members, 8 rows; from step 6 only rows 0-2 are needed (member 1's third row is long)
    mask = _prefix_mask([[10, 10, 6, 6, 6, 6, 4, 4], [10, 9, 9, 6, 5, 5, 4, 4]], 10)
    assert row_segments(mask, 10, 8) == [(0, 4, 8), (4, 6, 6), (6, 9, 3), (9, 10, 2)]
    assert row_segments(mask, 10, 8, min_saving=0.5) == [(0, 6, 8), (6, 10, 3)]
    assert row_segments(mask.flip(1), 10, 8) == [(0, 10, 8)]  # shortest first: nothing ends early
    holes = mask.clone()
    holes[0, 0, 3] = False  # not a prefix of valid steps
    assert row_segments(holes, 10, 8) == [(0, 10, 8)]
    assert row_segments(None, 10, 8) == [(0, 10, 8)]


def test_skipping_ended_rows_changes_no_output_state_or_gradient():
    torch.manual_seed(3)
    lstm = PeepholeLSTM(4, 5, layers=2, members=2)
    mask = _prefix_mask([[9, 9, 7, 3, 3, 2], [9, 8, 3, 3, 3, 1]], 9)
    x = torch.randn(2, 6, 9, 4) * mask.unsqueeze(-1)
    assert len(row_segments(mask, 9, 6)) > 1
    results = []
    for order in (torch.arange(6), torch.arange(6).flip(0)):  # reversed: one segment of every row
        xs = x[:, order].clone().requires_grad_()
        out, state = lstm(xs, mask[:, order])
        (out.pow(2).sum() + sum(h.sum() + c.pow(2).sum() for h, c in state)).backward()
        back = torch.argsort(order)
        results.append([out[:, back], *[t[:, back] for hc in state for t in hc], xs.grad[:, back],
                        *[p.grad.clone() for p in lstm.parameters()]])
        lstm.zero_grad()
    for segmented, whole in zip(*results, strict=True):
        torch.testing.assert_close(segmented, whole, rtol=1e-5, atol=1e-6)
