"""Touching hypotheses from sorted cell lists and bitsets, against fusion's incidence-matrix product."""

from __future__ import annotations

import numpy as np
import pytest

from drake_belief import ObjectBelief, fusion
from drake_belief._touching import footprint_overlaps_sparse


def naive_overlaps(a, b):
    """Every pair of footprints, intersected as Python sets."""
    return np.array(
        [[bool(set(fa.tolist()) & set(fb.tolist())) for fb in b.footprints] for fa in a.footprints], dtype=bool
    ).reshape(a.num_hypotheses, b.num_hypotheses)


def random_belief(rng, hypotheses, cells, size):
    footprints = []
    for _ in range(hypotheses):
        if rng.random() < 0.1:
            footprints.append([])
        else:
            start = int(rng.integers(0, cells - size))
            footprints.append(np.unique(rng.integers(start, start + size, size=size // 2 + 1)))
    return ObjectBelief(footprints, np.ones(hypotheses))


@pytest.mark.parametrize(
    ("seed", "count_a", "count_b"), [(0, 1, 1), (1, 5, 70), (2, 64, 64), (3, 130, 3), (4, 200, 257)]
)
def test_sparse_overlaps_are_the_incidence_product(seed, count_a, count_b):
    rng = np.random.default_rng(seed)
    a = random_belief(rng, count_a, 400, 30)
    b = random_belief(rng, count_b, 400, 30)
    expected = naive_overlaps(a, b)
    if hasattr(fusion, "footprint_overlaps"):  # the incidence-matrix product this replaces
        assert np.array_equal(fusion.footprint_overlaps(a, b), expected)
    result = footprint_overlaps_sparse(a, b)
    assert result.dtype == np.bool_ and result.shape == (count_a, count_b)
    assert np.array_equal(result, expected)
    assert np.array_equal(footprint_overlaps_sparse(b, a), expected.T)


def test_objects_far_apart_never_overlap():
    a = ObjectBelief([[0, 1], [2, 3]], [1, 1])
    b = ObjectBelief([[10, 11], [], [12]], [1, 1, 1])
    assert np.array_equal(footprint_overlaps_sparse(a, b), np.zeros((2, 3), dtype=bool))


def test_one_shared_cell_marks_exactly_the_pairs_that_cover_it():
    a = ObjectBelief([[0, 5], [1], [5, 6]], [1, 1, 1])
    b = ObjectBelief([[5], [6, 7], [8]], [1, 1, 1])
    expected = np.array([[True, False, False], [False, False, False], [True, True, False]])
    assert np.array_equal(footprint_overlaps_sparse(a, b), expected)


def test_shared_cells_far_apart_in_flat_index_use_the_search_and_agree():
    """Shared cells spread over a wide flat-index span (a binary search instead of the lookup table)."""
    a = ObjectBelief([[0, 1], [200_000], [7]], [1, 1, 1])
    b = ObjectBelief([[1], [200_000, 200_001], [5], [0, 199_999]], [1, 1, 1, 1])
    expected = naive_overlaps(a, b)
    assert expected.any()
    assert np.array_equal(footprint_overlaps_sparse(a, b), expected)
    assert np.array_equal(footprint_overlaps_sparse(b, a), expected.T)
