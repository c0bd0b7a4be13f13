"""The portable products (pipeline/kernels.py): torch's values within float32 rounding, an order fixed by the
shapes (not the threads), installed under torch's own operators so that autograd and every caller use them."""

from __future__ import annotations

import pytest
import torch

from pipeline import kernels

pytestmark = pytest.mark.versions  # torch kernels: run again on Python 3.12 beside LeRobot (.ci/run)


@pytest.fixture(scope="module")
def installed() -> bool:
    assert kernels.install_products(), "the tests run under portable numerics (tests/conftest.py)"
    return True


@pytest.mark.parametrize(("e", "m", "k", "n"), [(1, 1, 1, 1), (1, 100, 384, 1536), (3, 65, 130, 63), (2, 7, 0, 5),
                                                (1, 200, 64, 129)])
def test_products_equal_a_float64_product_within_float32_rounding(e, m, k, n):
    g = torch.Generator().manual_seed(m * 1000 + n)
    a, b = torch.randn(e, m, k, generator=g), torch.randn(e, k, n, generator=g)
    exact = (a.double() @ b.double()).float()
    assert torch.allclose(kernels.products(a, b), exact, rtol=1e-5, atol=1e-5 * max(k, 1) ** 0.5)


def test_products_do_not_depend_on_the_thread_count():
    g = torch.Generator().manual_seed(0)
    a, b = torch.randn(2, 300, 200, generator=g), torch.randn(2, 200, 150, generator=g)
    before = torch.get_num_threads()
    try:
        results = []
        for threads in (1, 2, 3):
            torch.set_num_threads(threads)
            results.append(kernels.products(a, b))
    finally:
        torch.set_num_threads(before)
    assert torch.equal(results[0], results[1]) and torch.equal(results[0], results[2])


def test_torch_operators_run_the_portable_products_forward_and_backward(installed):
    g = torch.Generator().manual_seed(1)
    a = torch.randn(50, 70, generator=g, requires_grad=True)
    b = torch.randn(70, 30, generator=g, requires_grad=True)
    bias = torch.randn(30, generator=g, requires_grad=True)
    out = torch.addmm(bias, a, b)
    assert torch.equal(out, kernels.products(a.detach()[None], b.detach()[None])[0] + bias.detach())
    assert torch.equal(a.detach() @ b.detach(), kernels.products(a.detach()[None], b.detach()[None])[0])
    out.sum().backward()
    ones = torch.ones(50, 30)
    assert torch.equal(a.grad, kernels.products(ones[None], b.detach().t().contiguous()[None])[0])
    batched = torch.randn(4, 5, 6, generator=g), torch.randn(4, 6, 7, generator=g)
    assert torch.equal(torch.bmm(*batched), kernels.products(*batched))
    vector = torch.randn(70, generator=g)
    assert torch.equal(torch.mv(a.detach(), vector), kernels.products(a.detach()[None], vector.view(1, -1, 1))[0, :, 0])
    linear = torch.nn.Linear(70, 30)
    assert torch.allclose(linear(a.detach()), a.detach() @ linear.weight.detach().t() + linear.bias.detach(),
                          rtol=0, atol=0)


def test_other_dtypes_keep_torchs_kernels(installed):
    a, b = torch.randn(8, 9, dtype=torch.float64), torch.randn(9, 4, dtype=torch.float64)
    assert torch.allclose(a @ b, (a.unsqueeze(-1) * b.unsqueeze(0)).sum(1))
    assert (a @ b).dtype == torch.float64
