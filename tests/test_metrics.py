import itertools

import numpy as np
import pytest

from momba.evaluation import (
    cardinality,
    equally_spaced_preferences,
    expected_utility,
    front_metrics,
    hypervolume,
    pareto_front,
    sparsity,
    validate_preferences,
)


def brute_force_front(points):
    keep = []
    for i, p in enumerate(points):
        dominated = any(np.all(q >= p) and np.any(q > p) for j, q in enumerate(points) if j != i)
        if not dominated:
            keep.append(tuple(p))
    return np.array(sorted(set(keep)))


def inclusion_exclusion_hv(points, ref):
    """Exact HV as the measure of a union of boxes [ref, p], by inclusion-exclusion."""
    boxes = [np.maximum(p - ref, 0.0) for p in points]
    total = 0.0
    for size in range(1, len(boxes) + 1):
        for subset in itertools.combinations(boxes, size):
            total += (-1) ** (size + 1) * np.prod(np.min(subset, axis=0))
    return total


@pytest.mark.parametrize("d", [2, 3])
def test_pareto_front_matches_brute_force(d):
    rng = np.random.default_rng(d)
    for _ in range(20):
        # integer grid so ties and duplicates happen
        points = rng.integers(0, 5, size=(12, d)).astype(float)
        np.testing.assert_array_equal(pareto_front(points), brute_force_front(points))
        assert cardinality(points) == len(brute_force_front(points))


@pytest.mark.parametrize("d", [2, 3, 4])
def test_hypervolume_matches_inclusion_exclusion(d):
    rng = np.random.default_rng(10 + d)
    for _ in range(10):
        points = rng.uniform(-1.0, 3.0, size=(7, d))
        ref = np.full(d, -0.5)
        assert hypervolume(points, ref) == pytest.approx(inclusion_exclusion_hv(points, ref))


def test_hypervolume_closed_forms():
    assert hypervolume([[2.0, 3.0]], [0.0, 0.0]) == pytest.approx(6.0)
    assert hypervolume([[2.0, 3.0, 4.0]], [1.0, 1.0, 1.0]) == pytest.approx(1 * 2 * 3)
    # two-point staircase: 1*2 + 2*1 - overlap 1*1
    assert hypervolume([[1.0, 2.0], [2.0, 1.0]], [0.0, 0.0]) == pytest.approx(3.0)
    # dominated and below-reference points add nothing
    assert hypervolume([[1.0, 2.0], [0.5, 0.5], [-1.0, 5.0]], [0.0, 0.0]) == pytest.approx(2.0)
    assert hypervolume([[-1.0, -2.0]], [0.0, 0.0]) == 0.0


def test_expected_utility_hand_example():
    points = np.array([[3.0, 0.0], [0.0, 3.0], [2.0, 2.0]])
    prefs = np.array([[1.0, 0.0], [0.5, 0.5], [0.0, 1.0]])
    # max utilities: 3, 2, 3
    assert expected_utility(points, prefs) == pytest.approx(8.0 / 3.0)


def test_sparsity_hand_example():
    # front sorted per objective: obj0 0,1,3 -> gaps 1,2; obj1 0,2,3 -> gaps 2,1
    points = np.array([[0.0, 3.0], [1.0, 2.0], [3.0, 0.0], [0.5, 0.5]])  # last dominated
    assert sparsity(points) == pytest.approx((1 + 4 + 4 + 1) / 2)
    assert sparsity([[1.0, 1.0]]) == 0.0


def test_front_metrics_defaults_to_zero_reference():
    points = np.array([[1.0, 2.0], [2.0, 1.0]])
    prefs = equally_spaced_preferences(2, 3)
    m = front_metrics(points, prefs)
    assert m["hv"] == pytest.approx(3.0)
    assert m["cardinality"] == 2
    assert m["eum"] == pytest.approx((2.0 + 1.5 + 2.0) / 3)


def test_equally_spaced_two_objectives_exact():
    w = equally_spaced_preferences(2, 100)
    assert w.shape == (100, 2)
    k = np.arange(100)
    np.testing.assert_array_equal(w[:, 0], k / 99)
    np.testing.assert_array_equal(w[:, 1], 1 - k / 99)


@pytest.mark.parametrize("d", [3, 4])
def test_equally_spaced_many_objectives(d):
    w = equally_spaced_preferences(d, 100)
    assert w.shape == (100, d)
    assert np.all(w >= 0)
    np.testing.assert_allclose(w.sum(axis=1), 1.0, atol=1e-12)
    for corner in np.eye(d):
        assert np.any(np.all(np.isclose(w, corner, atol=1e-9), axis=1))
    np.testing.assert_array_equal(w, equally_spaced_preferences(d, 100))
    # well spread: no two points nearly coincide
    dist = np.linalg.norm(w[:, None] - w[None], axis=-1) + np.eye(100) * 9
    assert dist.min() > (0.08 if d == 3 else 0.15)


def test_bad_inputs_are_one_line_errors():
    cases = [
        (lambda: validate_preferences([0.5, 0.5, 0.0], 2), "length 2"),
        (lambda: validate_preferences([1.5, -0.5], 2), "non-negative"),
        (lambda: validate_preferences([0.3, 0.3], 2), "summing to 1"),
        (lambda: hypervolume([[1.0, 2.0]], [0.0, 0.0, 0.0]), "shape (2,)"),
        (lambda: hypervolume(np.zeros((0, 2)), [0.0, 0.0]), "empty"),
        (lambda: pareto_front([]), "invalid"),
        (lambda: equally_spaced_preferences(1), "d=1"),
        (lambda: equally_spaced_preferences(3, 2), "n=2"),
    ]
    for call, fragment in cases:
        with pytest.raises(ValueError) as info:
            call()
        message = str(info.value)
        assert "\n" not in message
        assert fragment in message, message
