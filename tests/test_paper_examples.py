"""The 1-D examples of the paper (Figs. 2-5, Secs. IV-D, VI-A, VI-B) as tests of the belief core.

The worlds come from ``paper_worlds`` (built with the core API; the example
``examples/paper_1d.py`` draws the same worlds, and ``test_examples_paper_1d.py``
checks that its numbers are these); the claims checked are the paper's text.
Cell numbers in comments and names are the paper's (1-based); indices in code
are 0-based, so "cell 7" is index 6.
"""

import numpy as np
import paper_worlds as paper
import pytest
from fusion_reference import brute_force_posterior

from drake_belief import entropy

PSI = paper.PSI


def cell(number):
    """0-based index of the paper's 1-based cell / location number."""
    return number - 1


# -- Fig. 2: object observations only -----------------------------------------------------


def test_fig2_world_is_the_papers():
    world = paper.fig2_world()
    (belief,) = world.beliefs
    assert world.grid.shape == (10, 1, 1)
    assert world.occupancy.prior == 0.3
    assert set(belief.footprint_sizes) == {3}
    location = paper.location_distribution(belief, belief.probabilities)
    np.testing.assert_allclose(location[[cell(5), cell(6), cell(7)]], 1 / 3)
    assert location.sum() == pytest.approx(1.0)
    assert not world.occupancy.observed.any()


def test_fig2_cell_occupancies_match_the_paper():
    posterior = paper.fig2_world().posterior()
    occupancy = posterior.occupancy.reshape(-1)
    expected = np.full(10, PSI)
    expected[cell(7)] = 1.0  # every location covers cell 7
    expected[[cell(6), cell(8)]] = 2 / 3 + PSI / 3  # 0.7667
    expected[[cell(5), cell(9)]] = 1 / 3 + 2 * PSI / 3  # 0.5333
    np.testing.assert_allclose(occupancy, expected, atol=1e-6)
    assert np.round(occupancy[[cell(7), cell(6), cell(5), cell(1)]], 4).tolist() == [1.0, 0.7667, 0.5333, 0.3]


def test_fig2_object_distribution_is_unchanged():
    world = paper.fig2_world()
    posterior = world.posterior()
    np.testing.assert_allclose(posterior.objects[0].probabilities, world.beliefs[0].probabilities, atol=1e-12)


# -- Fig. 3: cell observations only -------------------------------------------------------


def test_fig3_observations():
    world = paper.fig3_world()
    p = world.occupancy.probabilities().reshape(-1)
    assert p[cell(4)] == pytest.approx(0.5, abs=1e-6)  # one hit of OctoMap's 0.7 from psi = 0.3
    assert np.all(p[[cell(5), cell(6), cell(7)]] < 0.01)  # many misses
    others = [cell(j) for j in (1, 2, 3, 8, 9, 10)]
    np.testing.assert_allclose(p[others], PSI, atol=1e-7)
    belief = world.beliefs[0]
    np.testing.assert_allclose(paper.location_distribution(belief, belief.probabilities)[:8], 1 / 8)


def test_fig3_posterior_matches_eqn_9_by_hand():
    """P(x | w) ∝ prod_{j in [x, x+2]} p_j / psi, uniform filter (Eqn 9)."""
    world = paper.fig3_world()
    p = world.occupancy.probabilities().reshape(-1)
    weights = np.array([np.prod(p[x : x + 3] / PSI) for x in range(8)])
    expected = weights / weights.sum()
    posterior = world.posterior()
    np.testing.assert_allclose(posterior.objects[0].probabilities, expected, rtol=1e-6)


def test_fig3_posterior_is_multimodal_and_prefers_x_2():
    posterior = paper.fig3_world().posterior()
    location = posterior.objects[0].probabilities  # hypotheses are the starts 0..7
    # Locations 3-7 overlap the free cells 5-7: "highly unlikely".
    assert location[cell(3) : cell(7) + 1].sum() < 0.05
    # Modes on both sides of the free cells; the weak hit of cell 4 favours x = 2 over x = 1.
    assert int(np.argmax(location)) == cell(2)
    assert location[cell(2)] > location[cell(1)] > location[cell(3)]
    assert location[cell(8)] > location[cell(7)]
    assert location[cell(8)] > 0.2 and location[cell(1)] > 0.2
    assert entropy(location) < 0.6 * entropy(np.full(8, 1 / 8))  # "drastically narrowed"


def test_fig3_unobserved_cells_2_and_3_beat_observed_cell_4():
    world = paper.fig3_world()
    occupancy = world.posterior().occupancy.reshape(-1)
    observed = world.occupancy.observed.reshape(-1)
    assert not observed[cell(2)] and not observed[cell(3)] and observed[cell(4)]
    assert occupancy[cell(2)] > occupancy[cell(4)]
    assert occupancy[cell(3)] > occupancy[cell(4)]
    # The occupancy belief changed although the object was never seen: the
    # object must exist, and it must be left or right of the free cells.
    assert np.all(occupancy[[cell(1), cell(8), cell(9), cell(10)]] > PSI + 0.1)
    assert np.all(occupancy[[cell(5), cell(6), cell(7)]] < 0.05)


# -- Fig. 5: uncertain length --------------------------------------------------------------


def test_fig5_world_is_the_papers():
    world = paper.fig5_world()
    (belief,) = world.beliefs
    p = world.occupancy.probabilities().reshape(-1)
    assert p[cell(7)] == pytest.approx(0.01, abs=1e-7) and p[cell(8)] == pytest.approx(0.99, abs=1e-7)
    assert paper.length_probabilities(belief, belief.probabilities) == pytest.approx({3: 0.5, 5: 0.5})
    # "all locations for L = 5 states cause the object to overlap cell 7"
    for (length, _), footprint, probability in zip(belief.labels, belief.footprints, belief.probabilities):
        if length == 5 and probability > 0:
            assert cell(7) in footprint


def test_fig5_probability_moves_from_the_longer_to_the_shorter_object():
    world = paper.fig5_world()
    belief = world.beliefs[0]
    posterior = world.posterior().objects[0].probabilities
    lengths = paper.length_probabilities(belief, posterior)
    assert lengths[3] + lengths[5] == pytest.approx(1.0)
    assert round(lengths[5], 2) == 0.10  # "drop from 0.50 to 0.10"
    assert lengths[3] > 0.85


def test_fig5_location_3_goes_from_most_to_least_likely_long_state():
    world = paper.fig5_world()
    belief = world.beliefs[0]
    posterior = world.posterior().objects[0].probabilities
    before = paper.location_distribution(belief, belief.probabilities, length=5)
    after = paper.location_distribution(belief, posterior, length=5)
    support = before > 0
    assert int(np.argmax(before)) == cell(3)
    assert int(np.argmin(np.where(support, after, np.inf))) == cell(3)  # it does not reach the occupied cell 8


def test_fig5_mass_moves_left_and_cell_8_is_explained_by_stuff():
    world = paper.fig5_world()
    belief = world.beliefs[0]
    posterior = world.posterior()
    before = paper.location_distribution(belief, belief.probabilities)
    after = paper.location_distribution(belief, posterior.objects[0].probabilities)
    starts = np.arange(10)
    assert (after * starts).sum() < (before * starts).sum() - 0.3
    assert after[cell(5)] < before[cell(5)] / 2 and after[cell(6)] < before[cell(6)] / 2
    # The two most likely short states do not cover cell 8: 'stuff' explains it.
    probabilities = posterior.objects[0].probabilities
    short = [h for h, (length, _) in enumerate(belief.labels) if length == 3]
    best_two = sorted(short, key=lambda h: -probabilities[h])[:2]
    assert all(cell(8) not in belief.footprint(h) for h in best_two)
    # The cells keep their strong evidence: the object may still cover cell 8, and
    # only the little mass left on states covering cell 7 lifts it from 0.01.
    occupancy = posterior.occupancy.reshape(-1)
    assert 0.99 <= occupancy[cell(8)] < 0.995
    assert occupancy[cell(7)] < 0.2


# -- Fig. 4: two objects --------------------------------------------------------------------


def overlapping_pairs(world):
    footprints_1, footprints_2 = world.beliefs[0].footprints, world.beliefs[1].footprints
    return np.array([[np.intersect1d(a, b).size > 0 for b in footprints_2] for a in footprints_1])


@pytest.mark.parametrize("cells_free", [False, True])
def test_fig4_no_overlapping_joint_state_has_posterior_mass(cells_free):
    world = paper.fig4_world(cells_2_and_10_free=cells_free)
    overlapping = overlapping_pairs(world)
    filter_joint = np.outer(world.beliefs[0].probabilities, world.beliefs[1].probabilities)
    assert filter_joint[overlapping].sum() > 0.3  # the product of marginals ignores the constraint
    posterior = world.posterior()
    joint = posterior.joint(0, 1)
    assert np.all(joint[overlapping] == 0.0)
    assert joint.sum() == pytest.approx(1.0)
    np.testing.assert_allclose(joint.sum(axis=1), posterior.objects[0].probabilities, atol=1e-12)
    np.testing.assert_allclose(joint.sum(axis=0), posterior.objects[1].probabilities, atol=1e-12)


def test_fig4_obj_1_lies_left_of_obj_2():
    world = paper.fig4_world()
    joint = world.posterior().joint(0, 1)
    for h1, (length_1, x1) in enumerate(world.beliefs[0].labels):
        for h2, (_, x2) in enumerate(world.beliefs[1].labels):
            if joint[h1, h2] > 0:
                assert x2 >= x1 + length_1


def test_fig4_most_likely_joint_state():
    numbers = paper.fig4_numbers()["c"]
    assert numbers["most_likely_joint"] == (cell(3), cell(6))
    assert numbers["most_likely_joint_probability"] == pytest.approx(0.2, abs=0.03)
    joint = np.array(numbers["joint"])
    assert np.all(np.tril(joint) == 0.0)  # only above the diagonal


def test_fig4_posterior_marginals():
    world = paper.fig4_world()
    object_1, object_2 = world.beliefs
    posterior = world.posterior()
    long_before = paper.location_distribution(object_1, object_1.probabilities, length=5)
    long_after = paper.location_distribution(object_1, posterior.objects[0].probabilities, length=5)
    # "the length L must be 3 [at] the two right-most obj 1 locations"
    assert np.all(long_before[[cell(4), cell(5)]] > 0)
    assert np.all(long_after[[cell(4), cell(5)]] == 0)
    # "Locations in the middle are less likely for both objects"
    before_1 = paper.location_distribution(object_1, object_1.probabilities)
    after_1 = paper.location_distribution(object_1, posterior.objects[0].probabilities)
    before_2 = paper.location_distribution(object_2, object_2.probabilities)
    after_2 = paper.location_distribution(object_2, posterior.objects[1].probabilities)
    assert np.all(after_1[[cell(4), cell(5)]] < before_1[[cell(4), cell(5)]])
    assert np.all(after_2[[cell(4), cell(5)]] < before_2[[cell(4), cell(5)]])


def test_fig4_cells_2_and_10_free_concentrate_the_joint():
    open_world = paper.fig4_world()
    world = paper.fig4_world(cells_2_and_10_free=True)
    p = world.occupancy.probabilities().reshape(-1)
    assert p[cell(2)] < 0.05 and p[cell(10)] < 0.05
    object_1 = world.beliefs[0]
    posterior = world.posterior()
    joint = posterior.joint(0, 1)
    allowed = {(3, cell(3), cell(6)), (3, cell(3), cell(7)), (3, cell(4), cell(7))}
    mass = sum(
        joint[h1, h2]
        for h1, (length_1, x1) in enumerate(object_1.labels)
        for h2, (_, x2) in enumerate(world.beliefs[1].labels)
        if (length_1, x1, x2) in allowed
    )
    assert mass > 0.85
    assert entropy(joint.reshape(-1)) < entropy(open_world.posterior().joint(0, 1).reshape(-1)) - 0.8
    lengths = paper.length_probabilities(object_1, posterior.objects[0].probabilities)
    assert round(lengths[3], 2) == 0.98
    location = paper.location_distribution(object_1, posterior.objects[0].probabilities)
    # "basically only two likely locations for obj 1", and 3 (two joint states) beats 4 (one).
    assert location[cell(3)] + location[cell(4)] > 0.9
    assert location[cell(3)] > location[cell(4)]


# -- all of them against the naive enumeration of the generative model --------------------

WORLDS = {
    "fig2": paper.fig2_world,
    "fig3": paper.fig3_world,
    "fig5": paper.fig5_world,
    "fig4c": paper.fig4_world,
    "fig4d": lambda: paper.fig4_world(cells_2_and_10_free=True),
}


@pytest.mark.parametrize("name", WORLDS)
def test_paper_world_matches_brute_force_enumeration(name):
    world = WORLDS[name]()
    posterior = world.posterior()
    reference = brute_force_posterior(
        [[set(f.tolist()) for f in b.footprints] for b in world.beliefs],
        [b.probabilities for b in world.beliefs],
        world.occupancy.probabilities().reshape(-1),
        world.occupancy.effective_prior,
    )
    for fused, expected in zip(posterior.objects, reference["marginals"]):
        np.testing.assert_allclose(fused.probabilities, expected, atol=1e-9)
    np.testing.assert_allclose(posterior.occupancy.reshape(-1), reference["occupancy"], atol=1e-9)
    if len(world.beliefs) == 2:
        np.testing.assert_allclose(posterior.joint(0, 1), reference["joint01"], atol=1e-9)


# -- the example's setup helpers -----------------------------------------------------------


def test_segment_belief_spans_the_domain_and_rejects_starts_outside_it():
    grid = paper.paper_grid()
    belief = paper.segment_belief(grid, {3: {0: 1.0}, 5: {5: 1.0}})
    assert belief.num_hypotheses == 8 + 6
    assert belief.labels[0] == (3, 0) and belief.labels[-1] == (5, 5)
    with pytest.raises(ValueError, match="outside the world"):
        paper.segment_belief(grid, {5: {6: 1.0}})


def test_probability_after_observations():
    assert paper.probability_after_observations() == pytest.approx(PSI)
    assert paper.probability_after_observations(hits=1) == pytest.approx(0.5)
    assert paper.probability_after_observations(misses=10) < paper.probability_after_observations(misses=1) < PSI
