"""fuse(..., contact_stuff_prior=...): the contact sets' cells without evidence hold stuff with a stated prior.

Exact against enumeration of every joint object and labelled-cell state, the
stuff prior of those cells replaced (their evidence, none, enters as the
likelihood ratio 1 either way). The worlds are those of test_contact_sets with
the grid's prior at 0.5 (its cells at the old prior are the cells without
evidence): 0.5 is exact in float32 log-odds, so the grid's p_j of a cell
without evidence is the prior exactly, as fusion's likelihood ratio 1 takes it.
"""

from __future__ import annotations

import numpy as np
import pytest
from contact_reference import assert_agrees_with_enumeration, brute_force_contact
from test_contact_sets import CASES as GIVEN_CASES
from test_contact_sets import MOTIONS, TOLERANCE, fused, world

from drake_belief import (
    InvalidParameterError,
    ObjectBelief,
    fuse,
)

PSI = 0.5
STUFF_PRIOR = 0.02
CASES = [(name, [PSI if v == 0.3 else v for v in p], *rest) for name, p, *rest in GIVEN_CASES]


def fused_with_prior(case, prior):
    return fused(case, psi=PSI, contact_stuff_prior=prior)


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_posteriors_and_queries_match_enumeration_with_a_contact_stuff_prior(case):
    grid, occupancy, beliefs, posterior = fused_with_prior(case, STUFF_PRIOR)
    _, _, footprints, priors, sets, _ = case
    p = occupancy.fusion_probabilities().reshape(-1)
    in_a_set = np.zeros(grid.num_cells, dtype=bool)
    in_a_set[np.concatenate([np.array(c) for c in sets])] = True
    no_evidence = ~occupancy.observed.reshape(-1) & ~occupancy.swept.reshape(-1)
    assert (no_evidence & in_a_set).any()  # every case has such cells: the prior matters
    stuff_prior = np.where(no_evidence & in_a_set, STUFF_PRIOR, PSI)
    queries = MOTIONS + [([2, 3, 4], (0,), None), ([1, 4, 5, 6], (), [4, 6]), ([0, 1, 2], (0,), [2])]
    reference = brute_force_contact(footprints, priors, p, PSI, sets, queries, stuff_prior=stuff_prior)
    assert_agrees_with_enumeration(posterior, reference, queries, TOLERANCE)


def test_the_grids_prior_as_the_contact_stuff_prior_is_the_literal_model():
    for case in CASES:
        _, occupancy, beliefs, posterior = fused_with_prior(case, PSI)
        literal = fuse(beliefs, occupancy, contact_sets=case[4])
        for a, b in zip(posterior.objects, literal.objects):
            np.testing.assert_allclose(a.probabilities, b.probabilities, atol=1e-12)
        np.testing.assert_allclose(posterior.occupancy, literal.occupancy, atol=1e-12)


def test_a_rarer_stuff_prior_makes_a_contact_stronger_evidence_for_the_object_that_reaches_it():
    case = CASES[0]  # the set [3, 4]: hypothesis 1 covers cell 3, hypothesis 2 cell 4; cell 3 has no evidence
    weights = [fused_with_prior(case, prior)[3].objects[0].probabilities[0] for prior in (0.2, 0.02, 0.002)]
    assert weights[0] > weights[1] > weights[2]  # the hypothesis reaching no set loses as stuff gets rarer


@pytest.mark.parametrize("prior", [0.0, 1.0, -0.1, 1.5, float("nan"), True, "0.1", [0.1]])
def test_a_bad_contact_stuff_prior_is_refused_and_named(prior):
    _, probabilities, footprints, priors, sets, _ = CASES[0]
    _, occupancy = world(probabilities, psi=PSI)
    before = occupancy.log_odds.copy()
    with pytest.raises(InvalidParameterError, match="contact_stuff_prior"):
        fuse([ObjectBelief(footprints[0], priors[0])], occupancy, contact_sets=sets, contact_stuff_prior=prior)
    np.testing.assert_array_equal(occupancy.log_odds, before)


def test_sample_worlds_draw_the_sets_stuff_with_the_prior():
    case = CASES[2]
    _, _, _, posterior = fused_with_prior(case, STUFF_PRIOR)
    n = 20000
    occupied, _ = posterior.sample_worlds(n, seed=5)
    for cells in case[4]:
        assert occupied[:, cells].any(axis=1).all()  # every world satisfies every set
    expected = posterior.occupancy.reshape(-1)  # exact against enumeration above
    standard_error = np.sqrt(np.maximum(expected * (1 - expected), 1e-12) / n)
    assert np.all(np.abs(occupied.mean(axis=0) - expected) <= 4.0 * standard_error + 1e-12)
