import copy
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from pipeline.nets import fused
from pipeline.nets.peephole import PeepholeLSTM, row_segments
from pipeline.nets.pvae import KernelOutOfDate, PairedAutoencoders, PVAEConfig, eager_maths_digest, use_fused

pytestmark = pytest.mark.versions  # run again on Python 3.12 beside LeRobot (.ci/run)

# A forward-reading encoder from its last layer, language weight 1: what these tests were written for.
PLAIN = {"reverse_input": False, "encoder_state": "last_output", "alpha": 1.0}


def test_the_kernel_builds_here():
    # CI machines have gcc and ninja: the fast path must not silently fall back there.
    assert fused.available()


@pytest.mark.parametrize("peepholes", [True, False])
def test_fused_cell_matches_the_eager_cell_values_and_gradients(peepholes):
    torch.manual_seed(0)
    eager = PeepholeLSTM(6, 8, layers=2, peepholes=peepholes, members=3)
    fast = copy.deepcopy(eager)
    assert use_fused(fast)
    x = torch.randn(3, 4, 7, 6)
    mask = torch.arange(7).view(1, 1, 7) < torch.tensor([7, 3, 5, 1]).view(1, 4, 1).expand(3, 4, 1)  # 4 lengths
    outputs = []
    for model in (eager, fast):
        xi = x.clone().requires_grad_()
        out, state = model(xi, mask)
        (out.pow(2).sum() + state[-1][0].sum() + state[0][1].sum()).backward()
        outputs.append((out, state, xi.grad, [p.grad for p in model.parameters()]))
    (out_e, state_e, gx_e, gp_e), (out_f, state_f, gx_f, gp_f) = outputs
    torch.testing.assert_close(out_f, out_e, rtol=1e-5, atol=1e-6)
    for (h_e, c_e), (h_f, c_f) in zip(state_e, state_f, strict=True):
        torch.testing.assert_close(h_f, h_e, rtol=1e-5, atol=1e-6)
        torch.testing.assert_close(c_f, c_e, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(gx_f, gx_e, rtol=1e-4, atol=1e-6)
    for g_f, g_e in zip(gp_f, gp_e, strict=True):
        torch.testing.assert_close(g_f, g_e, rtol=1e-4, atol=1e-5)


def test_fused_pvae_loss_and_gradients_match_eager():
    torch.manual_seed(0)
    eager = PairedAutoencoders(PVAEConfig(**PLAIN, hidden=16, latent=8), [False, False]).eval()
    fast = copy.deepcopy(eager)
    use_fused(fast)
    lengths = torch.tensor([[10, 5, 8], [10, 10, 3]])
    mask = torch.arange(10).view(1, 1, 10) < lengths.unsqueeze(-1)
    words = torch.randint(1, 23, (2, 3, 5))
    batch = (words, words, torch.randn(2, 3, 10, 30), torch.rand(2, 3, 10, 5) * 2 - 1, mask)
    losses = []
    for model in (eager, fast):
        total = model.losses(*batch)["total"]
        total.sum().backward()
        losses.append((total, [p.grad for p in model.parameters()]))
    torch.testing.assert_close(losses[1][0], losses[0][0], rtol=1e-5, atol=1e-6)
    for g_f, g_e in zip(losses[1][1], losses[0][1], strict=True):
        torch.testing.assert_close(g_f, g_e, rtol=1e-4, atol=1e-5)


@pytest.mark.parametrize(("peepholes", "layers"), [(True, 2), (False, 3)])
def test_fused_recurrences_match_eager_across_segments_of_ended_rows(peepholes, layers):
    # A batch sorted longest first: the encoders and the decoder run several segments, each loop
    # over steps in C++ (FusedLayer, FusedDecoder), its state carried into the next segment.
    torch.manual_seed(1)
    config = PVAEConfig(**PLAIN, hidden=12, latent=6, action_layers=layers, peepholes=peepholes)
    eager = PairedAutoencoders(config, [True, False]).eval()
    fast = copy.deepcopy(eager)
    assert use_fused(fast)
    lengths = torch.tensor([[12, 12, 9, 4, 2], [12, 10, 10, 3, 1]])
    mask = torch.arange(12).view(1, 1, 12) < lengths.unsqueeze(-1)
    assert len(row_segments(mask, 12, 5)) == 4
    words = torch.randint(1, 23, (2, 5, 5))
    batch = (words, words, torch.randn(2, 5, 12, 30), torch.rand(2, 5, 12, 5) * 2 - 1, mask)
    results = []
    for model in (eager, fast):
        terms = model.losses(*batch)
        terms["total"].sum().backward()
        results.append((terms, {name: p.grad for name, p in model.named_parameters()}))
    (terms_e, grads_e), (terms_f, grads_f) = results
    for key in ("language", "action", "binding", "total"):
        torch.testing.assert_close(terms_f[key], terms_e[key], rtol=1e-5, atol=1e-6)
    assert grads_f.keys() == grads_e.keys()
    for name, grad in grads_e.items():
        assert grad is not None and grads_f[name] is not None, name
        torch.testing.assert_close(grads_f[name], grad, rtol=1e-4, atol=1e-5, msg=name)


def _pvae_step(precision: str, threads: int, members: int = 3) -> tuple[torch.Tensor, torch.Tensor]:
    """Losses and all gradients of one fused PVAE step (hidden 100: the products' real shapes)."""
    before = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        torch.manual_seed(0)
        model = PairedAutoencoders(PVAEConfig(**{**PLAIN, "reverse_input": True, "encoder_state": "all_layers"}), [True] * members)
        assert use_fused(model)
        lengths = torch.tensor([[30, 30, 30, 20, 20, 9, 5]] * members)  # longest first, several segments
        mask = torch.arange(30).view(1, 1, 30) < lengths.unsqueeze(-1)
        words = torch.randint(1, 23, (members, 7, 5))
        batch = (words, words, torch.randn(members, 7, 30, 30) * mask.unsqueeze(-1),
                 (torch.rand(members, 7, 30, 5) * 2 - 1) * mask.unsqueeze(-1), mask)
        with fused.matmul_precision(precision):
            total = model.losses(*batch)["total"]
            total.sum().backward()
        return total.detach(), torch.cat([p.grad.flatten() for p in model.parameters()])
    finally:
        torch.set_num_threads(before)


@pytest.mark.parametrize("precision", ["float32", "bfloat16"])
def test_fused_results_do_not_depend_on_the_thread_count(precision):
    # the rows are cut into blocks for two threads whatever the thread count, and the threads only share
    # the blocks out: every row's products and cell maths are the same, the partial sums of the bias and
    # peephole gradients are per group of rows and the weight gradients' per block (both fixed by the
    # batch), so 1 and 2 threads agree bit for bit
    (loss_1, grad_1), (loss_2, grad_2) = _pvae_step(precision, 1), _pvae_step(precision, 2)
    assert torch.equal(loss_1, loss_2) and torch.equal(grad_1, grad_2)


def test_bfloat16_products_stay_near_float32():
    loss_32, grad_32 = _pvae_step("float32", 2)
    loss_16, grad_16 = _pvae_step("bfloat16", 2)
    assert not torch.equal(grad_16, grad_32)  # the setting reaches the kernels
    torch.testing.assert_close(loss_16, loss_32, rtol=1e-3, atol=0)
    # bfloat16 keeps 8 bits of mantissa (relative rounding 2e-3); the gradient moves by about that
    assert (grad_16 - grad_32).norm() / grad_32.norm() < 1e-2
    assert torch.get_float32_matmul_precision() == "highest"


def test_bfloat16_without_the_amx_kernel_computes_the_same_products(tmp_path):
    # Where oneDNN's bfloat16 kernel does not run, the kernels round the same inputs to bfloat16 and
    # multiply them in float32: the same products, summed in another order.
    script = ("import torch, sys; sys.path.insert(0, '.'); from tests.nets.test_fused import _pvae_step; "
              "from pipeline.nets import fused; assert not fused.bfloat16_kernel(); "
              "torch.save(_pvae_step('bfloat16', 2), sys.argv[1])")
    out = tmp_path / "emulated.pt"
    subprocess.run([sys.executable, "-c", script, str(out)], check=True, cwd=Path(__file__).parents[2],
                   env={**os.environ, "PVAE_BF16_KERNEL": "0"})
    loss_emulated, grad_emulated = torch.load(out)
    loss, grad = _pvae_step("bfloat16", 2)
    torch.testing.assert_close(loss_emulated, loss, rtol=1e-5, atol=0)
    assert (grad_emulated - grad).norm() / grad.norm() < 1e-3


@pytest.fixture(scope="module")
def floor_builds(tmp_path_factory):
    """The kernels as bench/train.py --kernel-floors builds them."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))
    from kernel_floors import variant  # bench/kernel_floors.py: the kernel source with parts of its work removed

    labels = {"PVAE_NO_CELL_MATHS": "cell maths removed", "PVAE_NO_STEP_PRODUCTS": "per-step products removed"}
    folder = tmp_path_factory.mktemp("floors")
    return {name: fused.build(f"pvae_test_{name.lower()}", variant(label, folder)) for name, label in labels.items()}


def _layer_forward(module, inputs, weight):
    E, _, n, _ = inputs.shape
    h0 = torch.zeros(E, n, weight.shape[2] // 4)
    return module.layer_forward(inputs, h0, h0, weight, torch.zeros(E, weight.shape[2]), torch.empty(0), 0.8,
                                torch.empty(0), False)


@pytest.mark.slow  # two more builds of the kernel on a fresh machine
def test_the_kernel_floor_builds_remove_what_they_say(floor_builds):
    torch.manual_seed(0)
    inputs, weight = torch.randn(2, 5, 7, 3), torch.randn(2, 3 + 4, 16)  # 3 inputs, 4 hidden
    # no cell maths: every stored value is the build's constant, whatever the inputs
    hs, cs, tcs, acts = _layer_forward(floor_builds["PVAE_NO_CELL_MATHS"], inputs, weight)
    assert (acts == 0.5).all() and (hs == 0.1).all() and (cs == 0.1).all() and (tcs == 0.1).all()
    E, S, n, _ = inputs.shape
    h0, none = torch.zeros(E, n, 4), torch.empty(0)
    d_inputs, _, _, d_weight, d_bias, _ = floor_builds["PVAE_NO_CELL_MATHS"].layer_backward(
        torch.randn_like(hs), none, none, inputs, h0, h0, hs, cs, tcs, acts, weight, none, none, True, False)
    # the backward's stores too, whatever the incoming gradient: every gate gradient 0.01
    torch.testing.assert_close(d_bias, torch.full_like(d_bias, 0.01 * S * n), rtol=1e-6, atol=0)
    torch.testing.assert_close(d_inputs, (torch.full((16,), 0.01) @ weight[:, :3].transpose(1, 2)).view(2, 1, 1, 3)
                               .expand_as(d_inputs), rtol=1e-5, atol=1e-6)
    # the weight's gradient, summed inside the kernel: [x(t), h(t-1)] summed over rows and steps, times 0.01
    xs_sum = torch.cat([inputs.sum((1, 2)), torch.full((E, 4), 0.1 * (S - 1) * n)], 1)  # h(-1) = h0 = 0
    torch.testing.assert_close(d_weight, 0.01 * xs_sum.unsqueeze(-1).expand_as(d_weight), rtol=1e-5, atol=1e-6)
    # no products: the layer as built with a zero weight, and not as built with this one
    no_products = _layer_forward(floor_builds["PVAE_NO_STEP_PRODUCTS"], inputs, weight)
    built = fused.extension()
    for got, want in zip(no_products, _layer_forward(built, inputs, torch.zeros_like(weight)), strict=True):
        torch.testing.assert_close(got, want, rtol=0, atol=0)
    assert not torch.equal(no_products[0], _layer_forward(built, inputs, weight)[0])


def test_the_kernels_were_checked_against_the_eager_maths_as_they_are():
    """After an edit of the eager cell, recurrence or decoder: make the kernels compute the same, see the tests
    above pass, then set fused.CHECKED_AGAINST to this digest."""
    assert eager_maths_digest() == fused.CHECKED_AGAINST


def test_an_edited_eager_cell_refuses_the_kernels_instead_of_being_skipped(monkeypatch):
    from pipeline.nets.peephole import PeepholeLSTMCell

    model = PairedAutoencoders(PVAEConfig(**PLAIN, hidden=8, latent=4), [True])
    original = PeepholeLSTMCell.activate

    def activate(self, gates, state, valid=None):  # e.g. a dropout on the gates, which the kernels do not apply
        return original(self, torch.nn.functional.dropout(gates, 0.1, self.training), state, valid)

    monkeypatch.setattr(PeepholeLSTMCell, "activate", activate)
    with pytest.raises(KernelOutOfDate, match=r"the eager LSTM maths .* are not those the fused kernels were checked"):
        use_fused(model)
    assert use_fused(model, enabled=False) is False  # the eager path stays open



def test_a_build_killed_halfway_does_not_hold_up_the_next(tmp_path):
    """torch's in-progress marker (a plain file) outlives a killed build; the next build goes on regardless."""
    import subprocess
    import sys

    from pipeline.nets.fused import build_folder, module_name

    folder = build_folder(module_name())
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "lock").touch()  # as a build killed between creating the marker and removing it leaves it
    done = subprocess.run([sys.executable, "-c", "from pipeline.nets.fused import build; build()"],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert not (folder / "lock").exists()
