import pytest
import torch

from pipeline.nets.peephole import row_segments
from pipeline.nets.pvae import PairedAutoencoders, PVAEConfig, use_fused

pytestmark = pytest.mark.versions  # run again on Python 3.12 beside LeRobot (.ci/run)

# A forward-reading encoder from its last layer, language weight 1: what these tests were written for.
PLAIN = {"reverse_input": False, "encoder_state": "last_output", "alpha": 1.0}


def _batch(lengths=(100, 50), members=1):
    steps = max(lengths)
    mask = torch.tensor([[t < n for t in range(steps)] for n in lengths]).expand(members, -1, -1)
    words = torch.tensor([[0, 14, 16, 19, 0], [0, 12, 3, 5, 0]]).expand(members, -1, -1)
    vision = torch.rand(members, len(lengths), steps, 30) * mask.unsqueeze(-1)
    joints = (torch.rand(members, len(lengths), steps, 5) * 2 - 1) * mask.unsqueeze(-1)
    return words, words, vision, joints, mask


def test_pvae_losses_and_gradients():
    torch.manual_seed(0)
    model = PairedAutoencoders(PVAEConfig(**PLAIN))
    terms = model.losses(*_batch())
    assert set(terms) == {"language", "action", "binding", "kl", "total"}
    assert all(v.shape == (1,) and torch.isfinite(v).all() for v in terms.values()) and terms["kl"] > 0
    terms["total"].sum().backward()
    # The fast (shorter) action still sends gradient through the encoder's final state.
    assert model.action_encoder.lstm.cells[0].weight.grad.abs().sum() > 0


def test_prae_is_deterministic_and_has_no_kl():
    torch.manual_seed(0)
    model = PairedAutoencoders(PVAEConfig(**PLAIN), variational=[False])
    batch = _batch()
    first, second = model.losses(*batch), model.losses(*batch)
    assert first["kl"] == 0 and torch.equal(first["total"], second["total"])


def test_mixed_ensemble_samples_only_its_variational_members():
    torch.manual_seed(0)
    model = PairedAutoencoders(PVAEConfig(**PLAIN), variational=[False, True])
    batch = _batch(members=2)
    first, second = model.losses(*batch), model.losses(*batch)
    assert first["kl"][0] == 0 and first["kl"][1] > 0
    assert first["total"][0] == second["total"][0] and first["total"][1] != second["total"][1]


@pytest.mark.parametrize("decoder_vision", ["recorded", "first_frame"])
def test_the_action_decoder_reads_the_recorded_frames_or_the_scene_alone(decoder_vision):
    """``decoder_vision: first_frame`` trains the decoder on the first frame held, so it cannot follow the
    recorded motion; the encoder still reads every frame."""
    torch.manual_seed(0)
    model = PairedAutoencoders(PVAEConfig(**PLAIN, decoder_vision=decoder_vision), variational=[False])
    seen = {}

    def keep(name: str, position: int):
        def hook(module, args) -> None:  # a pre-hook that returns nothing leaves the arguments as they are
            seen.setdefault(name, args[position])
        return hook

    model.action_decoder.register_forward_pre_hook(keep("vision", 1))
    model.action_encoder.register_forward_pre_hook(keep("encoder", 0))
    batch = _batch()
    model.losses(*batch)
    vision = batch[2]
    held = vision[:, :, :1].expand_as(vision)
    assert torch.equal(seen["vision"], vision if decoder_vision == "recorded" else held)
    assert torch.equal(seen["encoder"][..., :30], vision)


@pytest.mark.parametrize("reverse_input, encoder_state", [(True, "all_layers"), (False, "last_output")])
def test_padding_does_not_change_a_short_sequence_encoding(reverse_input, encoder_state):
    torch.manual_seed(0)
    model = PairedAutoencoders(PVAEConfig(**{**PLAIN, "reverse_input": reverse_input, "encoder_state": encoder_state})).eval()
    _, _, vision, joints, mask = _batch()
    alone_mean, _ = model.encode_action(vision[:, 1:, :50], joints[:, 1:, :50])
    batched_mean, _ = model.encode_action(vision, joints, mask)
    torch.testing.assert_close(batched_mean[:, 1:], alone_mean)
    # and the loss of the short sample is the same alone as in the padded batch
    words = torch.tensor([[[0, 12, 3, 5, 0]]])
    alone = model.losses(words, words, vision[:, 1:, :50], joints[:, 1:, :50], mask[:, 1:, :50])
    batched = model.losses(words, words, vision[:, 1:], joints[:, 1:], mask[:, 1:])
    torch.testing.assert_close(batched["action"], alone["action"])


def test_the_encoder_reads_backwards_from_every_layers_final_state():
    torch.manual_seed(0)
    config = PVAEConfig(**{**PLAIN, "reverse_input": True, "encoder_state": "all_layers"})  # the reference code's encoder
    model = PairedAutoencoders(config).eval()
    assert model.action_encoder.head.mean.weight.shape[1] == 2 * config.hidden * config.action_layers
    _, _, vision, joints, mask = _batch()
    forwards = PairedAutoencoders(PVAEConfig(**{**PLAIN, "encoder_state": "all_layers"})).eval()
    forwards.load_state_dict(model.state_dict())
    backwards_mean, _ = model.encode_action(vision, joints, mask)
    inputs = torch.cat([vision, joints], -1)
    long_by_hand, _ = forwards.action_encoder(inputs.flip(2))  # the full row, reversed by hand
    short_by_hand, _ = forwards.action_encoder(inputs[:, :, :50].flip(2))  # the short row's 50 valid steps
    torch.testing.assert_close(backwards_mean[:, 0], long_by_hand[:, 0])
    torch.testing.assert_close(backwards_mean[:, 1], short_by_hand[:, 1])


def test_each_member_reads_in_its_own_order():
    """One member backwards and one forwards encode, word and action, exactly as in an ensemble of one
    order: methods that differ only in their reading order train as one batched model."""
    torch.manual_seed(0)
    config = PVAEConfig(**{**PLAIN, "encoder_state": "all_layers"})
    words, _, vision, joints, mask = _batch(members=2)
    weights = PairedAutoencoders(config, [True, True]).state_dict()

    def encodings(order):  # (language, action) latent means of both members
        model = PairedAutoencoders(config, [True, True], reverse=order).eval()
        model.load_state_dict(weights)
        return model.language_encoder(words)[0], model.encode_action(vision, joints, mask)[0]

    mixed, backwards, forwards = encodings((True, False)), encodings((True, True)), encodings((False, False))
    for part in (0, 1):
        assert torch.equal(mixed[part][0], backwards[part][0]) and torch.equal(mixed[part][1], forwards[part][1])
        assert not torch.equal(backwards[part][1], forwards[part][1])
    with pytest.raises(ValueError, match="1 reading-order flags for 2 ensemble members"):
        PairedAutoencoders(config, [True, True], reverse=[True])


@pytest.mark.parametrize("fused", [False, True])
def test_a_batch_sorted_longest_first_gives_the_same_losses_and_gradients(fused):
    """Sorted, the recurrences skip the rows that have ended (row_segments); nothing may change."""
    torch.manual_seed(4)
    model = PairedAutoencoders(PVAEConfig(**PLAIN), variational=[False, True])  # PRAE and PVAE
    assert use_fused(model, fused) == fused
    lengths = [[40, 40, 40, 20, 20, 20, 20, 12], [40, 40, 21, 20, 20, 20, 19, 12]]
    mask = torch.arange(40) < torch.tensor(lengths).unsqueeze(-1)
    words = torch.randint(1, 23, (2, 8, 5))
    words[..., 0] = words[..., -1] = 0
    vision = torch.rand(2, 8, 40, 30) * mask.unsqueeze(-1)
    joints = (torch.rand(2, 8, 40, 5) * 2 - 1) * mask.unsqueeze(-1)
    assert len(row_segments(mask, 40, 8)) == 3
    results = []
    for order in (torch.arange(8), torch.arange(8).flip(0)):  # reversed: one segment of every row
        model.eval()  # no sampling noise: the two orders must see the same function
        terms = model.losses(words[:, order], words[:, order], vision[:, order], joints[:, order], mask[:, order])
        terms["total"].sum().backward()
        results.append([*(terms[k] for k in ("language", "action", "binding", "kl")),
                        *[p.grad.clone() for p in model.parameters()]])
        model.zero_grad()
    for segmented, whole in zip(*results, strict=True):
        torch.testing.assert_close(segmented, whole, rtol=1e-4, atol=1e-6)


@pytest.mark.parametrize("fused", [False, True])
def test_stepping_the_action_decoder_gives_its_forward_pass(fused):
    """The closed loop decodes a step at a time (:meth:`ActionDecoder.step`): stepped through the recorded
    frames it gives what the whole-sequence pass gives, eager or fused."""
    torch.manual_seed(0)
    model = PairedAutoencoders(PVAEConfig(**PLAIN), variational=[False, True])
    use_fused(model, fused)
    _, _, vision, joints, _ = _batch(lengths=(40, 40), members=2)
    decoder = model.action_decoder
    z = torch.randn(2, 2, model.config.latent)
    with torch.no_grad():
        whole = decoder(z, vision, joints[:, :, 0])
        state, step, stepped = decoder.begin(z), joints[:, :, 0], [joints[:, :, 0]]
        for t in range(1, vision.shape[2]):
            step, state = decoder.step(vision[:, :, t - 1], step, state)
            stepped.append(step)
    torch.testing.assert_close(torch.stack(stepped, 2), whole, rtol=0, atol=1e-5 if fused else 0)
