"""The PVAE-BERT language encoder: the bundled MiniLM loads offline, encodes any text and fine-tunes."""

from __future__ import annotations

import re

import pytest
import torch

from pipeline.nets import bert
from pipeline.nets.bert import BertLanguageEncoder, PretrainedModelError

pytestmark = pytest.mark.versions  # run again on Python 3.12 beside LeRobot (.ci/run)

LATENT = 16
SENTENCES = ["push red slowly", "could you please shove the scarlet cube to the back, quickly?"]


@pytest.fixture(scope="module")
def encoder() -> BertLanguageEncoder:
    """Shared by the tests that do not change weights."""
    torch.manual_seed(0)
    return BertLanguageEncoder(latent=LATENT).eval()


def _adam_step(encoder: BertLanguageEncoder) -> None:
    """One fine-tuning step, as the training loop makes it (Adam over the parameters that need gradients)."""
    encoder.train()
    optimizer = torch.optim.Adam([p for p in encoder.parameters() if p.requires_grad], lr=1e-3)
    mean, log_variance = encoder(encoder.tokenize(SENTENCES))
    (mean.pow(2).sum() + log_variance.exp().sum()).backward()
    optimizer.step()


def _snapshot(module: torch.nn.Module) -> dict[str, torch.Tensor]:
    return {k: v.detach().clone() for k, v in module.state_dict().items()}


def _changed(before: dict[str, torch.Tensor], module: torch.nn.Module) -> set[str]:
    return {k for k, v in module.state_dict().items() if not torch.equal(before[k], v)}


def test_the_bundled_minilm_loads_offline(encoder):
    path = bert.bundled_model_path()
    assert path.is_dir() and (path / "config.json").is_file()
    assert bert.resolve_model("") == str(path)
    assert encoder.bert.config.num_hidden_layers == 6 and len(encoder.bert.encoder.layer) == 6
    assert encoder.bert.config.hidden_size == 384
    assert encoder.head.mean.weight.shape == (1, 384, LATENT)


def test_any_sentence_is_encoded_to_a_latent_mean(encoder):
    tokens = encoder.tokenize([*SENTENCES, "xyzzy plugh"])  # words no vocabulary of the study has
    assert tokens["input_ids"].shape == tokens["attention_mask"].shape and tokens["input_ids"].shape[0] == 3
    assert tokens["attention_mask"][0].sum() < tokens["attention_mask"][1].sum()  # padded to the longest
    with torch.no_grad():
        mean, log_variance = encoder(tokens)
        batched, _ = encoder({k: v.unsqueeze(0) for k, v in tokens.items()})  # the (1, B, L) ensemble shape
    assert mean.shape == log_variance.shape == (1, 3, LATENT) and torch.isfinite(mean).all()
    torch.testing.assert_close(batched, mean)
    assert not torch.allclose(mean[0, 0], mean[0, 1])
    with torch.no_grad():  # padding does not change a sentence's encoding (mean pooling over the mask)
        alone, _ = encoder(encoder.tokenize(SENTENCES[:1]))
    torch.testing.assert_close(alone[0, 0], mean[0, 0], rtol=1e-4, atol=1e-5)


def test_one_adam_step_fine_tunes_bert():
    torch.manual_seed(0)
    encoder = BertLanguageEncoder(latent=LATENT)
    assert all(p.requires_grad for p in encoder.parameters())
    layer0 = _snapshot(encoder.bert.encoder.layer[0])
    embeddings = _snapshot(encoder.bert.embeddings)
    _adam_step(encoder)
    assert "attention.self.query.weight" in _changed(layer0, encoder.bert.encoder.layer[0])
    assert "word_embeddings.weight" in _changed(embeddings, encoder.bert.embeddings)


def test_frozen_layers_stay_as_pretrained():
    torch.manual_seed(0)
    encoder = BertLanguageEncoder(latent=LATENT, freeze_layers=2)
    frozen = [encoder.bert.embeddings, *encoder.bert.encoder.layer[:2]]
    assert not any(p.requires_grad for module in frozen for p in module.parameters())
    assert all(p.requires_grad for layer in encoder.bert.encoder.layer[2:] for p in layer.parameters())
    before = [_snapshot(module) for module in [*frozen, encoder.bert.encoder.layer[5]]]
    _adam_step(encoder)
    for module, snapshot in zip(frozen, before[:-1], strict=True):
        assert not _changed(snapshot, module)
    assert "attention.self.query.weight" in _changed(before[-1], encoder.bert.encoder.layer[5])


def test_cls_and_mean_pooling_differ(encoder):
    cls = BertLanguageEncoder(latent=LATENT, pooling="cls").eval()
    cls.head.load_state_dict(encoder.head.state_dict())  # the same head: only the pooling differs
    tokens = encoder.tokenize(SENTENCES)
    with torch.no_grad():
        mean_pooled, _ = encoder(tokens)
        cls_pooled, _ = cls(tokens)
        hidden = encoder.bert(**tokens).last_hidden_state
        expected, _ = encoder.head(hidden[:, 0].unsqueeze(0))
    assert mean_pooled.shape == cls_pooled.shape == (1, 2, LATENT)
    assert not torch.allclose(mean_pooled, cls_pooled, atol=1e-3)
    torch.testing.assert_close(cls_pooled, expected)  # the CLS token's hidden state


def test_normalized_mean_pooling_is_the_unit_length_mean(encoder):
    unit = BertLanguageEncoder(latent=LATENT, pooling="mean_normalized").eval()
    unit.head.load_state_dict(encoder.head.state_dict())
    tokens = encoder.tokenize(SENTENCES)
    with torch.no_grad():
        got, _ = unit(tokens)
        hidden = encoder.bert(**tokens).last_hidden_state
        weights = tokens["attention_mask"].unsqueeze(-1).float()
        mean = (hidden * weights).sum(1) / weights.sum(1)
        expected, _ = encoder.head((mean / mean.norm(dim=-1, keepdim=True)).unsqueeze(0))
    assert mean.norm(dim=-1).min() > 2  # MiniLM's mean is far from unit length, so the scaling matters
    torch.testing.assert_close(got, expected)


def test_a_model_that_cannot_be_loaded_is_a_clear_error(tmp_path):
    missing = tmp_path / "no-such-model"
    with pytest.raises(PretrainedModelError, match=re.escape(f"bert.model '{missing}': no such model folder")):
        BertLanguageEncoder(str(missing))
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(PretrainedModelError, match=re.escape(f"bert.model '{empty}': cannot load a pretrained model")):
        BertLanguageEncoder(str(empty))
    with pytest.raises(PretrainedModelError, match="bert.pooling: must be one of mean, mean_normalized, cls"):
        BertLanguageEncoder(pooling="max")
    with pytest.raises(PretrainedModelError, match=r"bert.freeze_layers: the model has 6 layers \(got 7\)"):
        BertLanguageEncoder(freeze_layers=7)
