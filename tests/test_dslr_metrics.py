"""Chamfer and Earth Mover's distances: conventions, hand-computed values, determinism."""

from __future__ import annotations

import numpy as np
import pytest

from dslr.metrics import chamfer_distance, earth_movers_distance, nearest_distances


def test_chamfer_conventions_by_hand() -> None:
    a = np.array([[0.0, 0, 0], [1.0, 0, 0]])
    b = np.array([[0.0, 0, 0], [3.0, 0, 0], [0.0, 2, 0]])
    # a -> b: 0, 1 ; b -> a: 0, 2, 2 (sqrt(1 + 4) = 2.236 from (1,0,0), 2 from (0,0,0))
    assert chamfer_distance(a, b) == pytest.approx(0 + 1 + 0 + 4 + 4)
    assert chamfer_distance(a, b, reduction="mean") == pytest.approx(0.5 + 8 / 3)
    assert chamfer_distance(a, b, squared=False) == pytest.approx(1 + 2 + 2)
    assert chamfer_distance(a, b, reduction="mean", squared=False) == pytest.approx(0.5 + 4 / 3)
    np.testing.assert_allclose(nearest_distances(b, a), [0, 2, 2])


def test_chamfer_is_symmetric_zero_on_itself_and_scales() -> None:
    rng = np.random.default_rng(0)
    a = rng.normal(size=(500, 3))
    b = rng.normal(size=(300, 3))
    assert chamfer_distance(a, a) == 0.0
    assert chamfer_distance(a, b) == pytest.approx(chamfer_distance(b, a))
    # squared distances scale with the unit squared (metres -> network units divides by 120^2)
    assert chamfer_distance(a / 120, b / 120) == pytest.approx(chamfer_distance(a, b) / 120**2)


def test_chamfer_of_jittered_copy_matches_noise_variance() -> None:
    rng = np.random.default_rng(1)
    a = rng.uniform(-50, 50, size=(20_000, 3))  # sparse: the nearest neighbour of a jittered point is itself
    sigma = 0.01
    b = a + rng.normal(scale=sigma, size=a.shape)
    # mean squared offset per direction = 3 sigma^2
    assert chamfer_distance(a, b, reduction="mean") == pytest.approx(2 * 3 * sigma**2, rel=0.05)


def test_emd_exact_assignment_by_hand() -> None:
    a = np.array([[0.0, 0, 0], [10.0, 0, 0]])
    b = np.array([[9.0, 0, 0], [1.0, 0, 0]])
    assert earth_movers_distance(a, b) == pytest.approx(2.0)  # 0->1, 10->9; not the crossing 9 + 9
    assert earth_movers_distance(a, b, reduction="mean") == pytest.approx(1.0)


def test_emd_translation_seeded_and_subsampled() -> None:
    rng = np.random.default_rng(2)
    a = rng.uniform(-1, 1, size=(3000, 3))
    shift = np.array([5.0, 0, 0])
    # same size, same seed: the two samples pick the same indices, so the optimum is the translation
    assert earth_movers_distance(a, a + shift, n=256, reduction="mean") == pytest.approx(5.0, rel=1e-6)
    b = rng.uniform(-1, 1, size=(2500, 3))
    first = earth_movers_distance(a, b, n=256, seed=3)
    assert first == earth_movers_distance(a, b, n=256, seed=3)
    assert first != earth_movers_distance(a, b, n=256, seed=4)
    # fewer points than n: k = min(n, N, M)
    assert earth_movers_distance(a[:10], a[:10] + shift, n=1024) == pytest.approx(50.0)


def test_bad_inputs() -> None:
    with pytest.raises(ValueError, match="empty"):
        chamfer_distance(np.zeros((0, 3)), np.zeros((4, 3)))
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        earth_movers_distance(np.zeros((4, 2)), np.zeros((4, 3)))
    with pytest.raises(ValueError, match="reduction"):
        chamfer_distance(np.zeros((4, 3)), np.zeros((4, 3)), reduction="max")  # type: ignore[arg-type]
