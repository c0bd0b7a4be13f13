"""LeRobot-style statistics: exact per-episode quantiles and the streamed aggregate."""

import numpy as np
import pytest

from pipeline.formats.stats import (
    QUANTILE_KEYS,
    QUANTILES,
    ImageHistogram,
    StatsAggregate,
    sample_indices,
    vector_stats,
)

pytestmark = pytest.mark.versions  # run again on Python 3.12 beside LeRobot (.ci/run)


def test_vector_stats_are_numpys():
    values = np.random.default_rng(0).normal(size=(37, 5)).astype(np.float32)
    stats = vector_stats(values)
    np.testing.assert_array_equal(stats["mean"], values.astype(np.float64).mean(0))
    for key, q in zip(QUANTILE_KEYS, QUANTILES, strict=True):
        np.testing.assert_array_equal(stats[key], np.quantile(values.astype(np.float64), q, axis=0, method="inverted_cdf"))
    assert vector_stats(np.arange(4))["q50"].shape == (1,) and stats["count"].tolist() == [37]
    for n in range(1, 420):  # every length: the ranks are numpy's, float rounding of q * n included
        values = np.random.default_rng(n).normal(size=(n, 1))
        expected = np.quantile(values, QUANTILES, axis=0, method="inverted_cdf")
        np.testing.assert_array_equal([vector_stats(values)[k] for k in QUANTILE_KEYS], expected, err_msg=str(n))


def test_image_quantiles_from_the_histogram_equal_those_of_the_pixels():
    frames = np.random.default_rng(1).integers(0, 200, (3, 12, 16, 3), dtype=np.uint8)
    histogram = ImageHistogram()
    histogram.add(frames)
    stats = histogram.stats()
    pixels = frames.reshape(-1, 3).astype(np.float64) / 255
    for key, q in zip(QUANTILE_KEYS, QUANTILES, strict=True):
        np.testing.assert_allclose(stats[key].ravel(), np.quantile(pixels, q, axis=0, method="inverted_cdf"), rtol=0, atol=1e-12)
    np.testing.assert_allclose(stats["std"].ravel(), pixels.std(0), rtol=1e-12)
    assert stats["mean"].shape == (3, 1, 1) and stats["count"].tolist() == [3]


def test_aggregate_is_lerobots_rule():
    rng = np.random.default_rng(2)
    episodes = [rng.normal(i, 1 + i, size=(n, 2)) for i, n in enumerate((30, 45, 12))]
    stats = [vector_stats(e) for e in episodes]
    aggregate = StatsAggregate()
    for s in stats:
        aggregate.add(s)
    out = aggregate.stats()
    counts = np.array([len(e) for e in episodes], np.float64)[:, None]
    means = np.stack([s["mean"] for s in stats])
    total = (means * counts).sum(0) / counts.sum()
    variance = ((np.stack([s["std"] for s in stats]) ** 2 + (means - total) ** 2) * counts).sum(0) / counts.sum()
    np.testing.assert_allclose(out["mean"], np.concatenate(episodes).mean(0), rtol=1e-12)
    np.testing.assert_allclose(out["std"], np.sqrt(variance), rtol=1e-9)
    np.testing.assert_allclose(out["q10"], (np.stack([s["q10"] for s in stats]) * counts).sum(0) / counts.sum())
    assert out["count"].tolist() == [87] and np.array_equal(out["min"], np.concatenate(episodes).min(0))


def test_images_are_sampled_as_lerobot_samples_them():
    assert sample_indices(50) == list(range(50))
    picked = sample_indices(1000)
    assert len(picked) == 177 and picked[0] == 0 and picked[-1] == 999
