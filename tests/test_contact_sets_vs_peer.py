"""The exact contact-set posterior beside gpu_voxel_planning's one-voxel-per-set approximation.

``benchmarks/contact_sets_vs_peer.py`` prints the table; this checks what it
shows: both agree where the approximation's assumptions hold (equal, rare
priors across a set, no object), and differ where the grid's priors differ,
where two sets share a cell and where an object's hypotheses reach a set. The
exact numbers are also checked against brute-force enumeration.
"""

from __future__ import annotations

import numpy as np
import pytest
from contact_reference import brute_force_contact
from script_module import load_script


@pytest.fixture(scope="module")
def peer():
    return load_script("benchmarks/contact_sets_vs_peer.py", "contact_sets_vs_peer")


def world(peer, name):
    return next(w for w in peer.WORLDS if w.name == name)


def test_the_exact_numbers_are_the_enumeration(peer):
    for w in peer.WORLDS:
        posterior = peer.exact_posterior(w)
        p = posterior.evidence_probabilities().reshape(-1)
        footprints = [[list(f) for f in fps] for fps, _ in w.objects]
        priors = [list(q) for _, q in w.objects]
        reference = brute_force_contact(footprints, priors, p, peer.PSI, [list(c) for c in w.sets], [list(w.probe)])
        row = peer.comparison(w)
        np.testing.assert_allclose(row["exact"], reference["occupancy"][row["cells"]], atol=1e-9)
        assert row["probe_exact"] == pytest.approx(reference["collision"][0], abs=1e-9)


def test_they_agree_for_rare_equal_priors_and_no_object(peer):
    row = peer.comparison(world(peer, "rare, equal priors"))
    np.testing.assert_allclose(row["exact"], row["peer"], atol=0.01)  # "exactly one" is "at least one" when rare
    assert row["probe_exact"] == pytest.approx(row["probe_peer"], abs=0.01)


def test_they_differ_where_the_priors_differ_sets_share_cells_or_an_object_reaches_a_set(peer):
    unobserved = peer.comparison(world(peer, "unobserved cells (p = psi)"))
    assert min(np.subtract(unobserved["exact"], unobserved["peer"])) > 0.1  # more than one stuff cell is likely
    seen = peer.comparison(world(peer, "one cell seen occupied"))
    by_cell = dict(zip(seen["cells"], seen["exact"]))
    assert by_cell[2] > 0.9 and max(by_cell[j] for j in (1, 3, 4)) < 0.35  # the seen cell explains the contact
    assert len(set(seen["peer"])) == 1  # the approximation spreads it uniformly
    shared = peer.comparison(world(peer, "two sets sharing a cell"))
    assert shared["probe_exact"] - shared["probe_peer"] > 0.05
    reached = peer.comparison(world(peer, "a set an object's hypotheses reach"))
    prior = np.array(world(peer, "a set an object's hypotheses reach").objects[0][1])
    # The object's hypotheses that meet the set gain, the other loses; the approximation leaves the object alone.
    posterior = np.array(reached["objects"][0])
    assert posterior[0] < prior[0] - 0.1 and posterior[1] > prior[1] + 0.1
    assert reached["probe_exact"] - reached["probe_peer"] > 0.2
