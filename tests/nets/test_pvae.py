import torch
from torch.nn import functional as F

from pipeline.nets.pvae import PairedAutoencoders, PVAEConfig


def _batch(lengths=(100, 50), vocabulary=23):
    steps = max(lengths)
    mask = torch.tensor([[t < n for t in range(steps)] for n in lengths])
    words = F.one_hot(torch.tensor([[0, 14, 16, 19, 0], [0, 12, 3, 5, 0]]), vocabulary).float()
    vision = torch.rand(len(lengths), steps, 30) * mask.unsqueeze(-1)
    joints = (torch.rand(len(lengths), steps, 5) * 2 - 1) * mask.unsqueeze(-1)
    return words, vision, joints, mask


def test_pvae_losses_and_gradients():
    torch.manual_seed(0)
    model = PairedAutoencoders(PVAEConfig())
    terms = model.losses(*_batch())
    assert set(terms) == {"language", "action", "binding", "kl", "total"}
    assert all(torch.isfinite(v) for v in terms.values()) and terms["kl"] > 0
    terms["total"].backward()
    # The fast (shorter) action still sends gradient through the encoder's final state.
    assert model.action_encoder.lstm.cells[0].weight.grad.abs().sum() > 0


def test_prae_is_deterministic_and_has_no_kl():
    torch.manual_seed(0)
    model = PairedAutoencoders(PVAEConfig(variational=False))
    batch = _batch()
    first, second = model.losses(*batch), model.losses(*batch)
    assert first["kl"] == 0 and torch.equal(first["total"], second["total"])


def test_padding_does_not_change_a_short_sequence_encoding():
    torch.manual_seed(0)
    model = PairedAutoencoders(PVAEConfig()).eval()
    words, vision, joints, mask = _batch()
    alone_mean, _ = model.action_encoder(torch.cat([vision[1:, :50], joints[1:, :50]], -1))
    batched_mean, _ = model.action_encoder(torch.cat([vision, joints], -1), mask)
    torch.testing.assert_close(batched_mean[1:], alone_mean)
