"""A deliberately naive reference for contact sets: enumerate every joint object and labelled-cell state.

Every joint object state x and every stuff state of the cells is enumerated:
cells in a footprint hold that object's label (two labels in one cell are
impossible), every other cell holds stuff with probability psi (or a per-cell stuff prior), and the
grid's evidence enters as the likelihood ratio odds(p_j) / odds(psi), as in
:mod:`fusion_reference`. A world counts only if every contact set holds an
occupied cell (labelled or stuff). Only for tiny worlds; used by
``tests/test_contact_sets.py`` and ``tests/test_contact_stuff_prior.py``.
"""

from __future__ import annotations

import itertools

import numpy as np

from drake_belief import collision_probability, expected_information_gain


def brute_force_contact(footprints_per_object, priors_per_object, p, psi, contact_sets, motions=(), stuff_prior=None):
    """Exact posteriors given the contact sets.

    Args:
        footprints_per_object: per object, a list of sets of cell indices.
        priors_per_object: per object, filter probabilities.
        p: (C,) the grid's fusion probabilities p_j, in [0, 1).
        psi: prior occupancy.
        contact_sets: lists of cell indices, each holding at least one occupied cell.
        motions: cell lists C whose collision probability P(some cell of C occupied) is wanted, or
            ``(cells, ignore, stuff_cells)``: P(an object not in ``ignore`` meets C, or stuff lies in C and
            ``stuff_cells``; None: all of C), the meaning of ``collision_probability``'s options.
        stuff_prior: optional (C,) per-cell stuff priors psi_j (default psi everywhere): a cell not in a
            footprint holds stuff with psi_j, its evidence still entering as odds(p_j) / odds(psi) (the
            likelihood ratio of its observations, whatever the prior).

    Returns:
        dict with 'marginals' (list of arrays), 'joints' (dict (i, k) -> array), 'occupancy' ((C,)),
        'collision' (list per motion), 'contact' (list per motion: per object, (H_i, 2) P(x_i, outcome)),
        'total' (the evidence, up to the constant of the stuff prior).
    """
    p = np.asarray(p, dtype=np.float64)
    cells = p.shape[0]
    queries = []
    for motion in motions:
        motion_cells, ignore, stuff_cells = motion if isinstance(motion, tuple) else (motion, (), None)
        in_motion = np.zeros(cells, dtype=bool)
        in_motion[list(motion_cells)] = True
        stuff_mask = in_motion.copy()
        if stuff_cells is not None:
            stuff_mask[:] = False
            stuff_mask[[j for j in stuff_cells if in_motion[j]]] = True
        queries.append((in_motion, set(ignore), stuff_mask))
    ratio = (p / (1 - p)) / (psi / (1 - psi))
    prior = np.full(cells, float(psi)) if stuff_prior is None else np.asarray(stuff_prior, dtype=np.float64)
    sizes = [len(f) for f in footprints_per_object]
    objects = len(sizes)
    marginals = [np.zeros(n) for n in sizes]
    joints = {(i, k): np.zeros((sizes[i], sizes[k])) for i in range(objects) for k in range(i + 1, objects)}
    occupied = np.zeros(cells)
    collision = np.zeros(len(motions))
    outcome = [[np.zeros((n, 2)) for n in sizes] for _ in motions]
    total = 0.0
    stuff_states = [np.array(s, dtype=bool) for s in itertools.product([False, True], repeat=cells)]
    for x in itertools.product(*[range(n) for n in sizes]):
        weight_x = float(np.prod([priors_per_object[i][h] for i, h in enumerate(x)]))
        if weight_x == 0.0:
            continue
        label = np.full(cells, -1)
        impossible = False
        for i, h in enumerate(x):
            for j in footprints_per_object[i][h]:
                if label[j] >= 0:
                    impossible = True
                label[j] = i
        if impossible:
            continue
        covered = label >= 0
        for stuff in stuff_states:
            if np.any(stuff & covered):
                continue  # a labelled cell is not also stuff: count each m once
            weight = weight_x * float(np.prod(np.where(covered, ratio, np.where(stuff, prior * ratio, 1 - prior))))
            if weight == 0.0:
                continue
            full = covered | stuff
            if not all(full[list(c)].any() for c in contact_sets):
                continue
            total += weight
            for i, h in enumerate(x):
                marginals[i][h] += weight
            for (i, k), joint in joints.items():
                joint[x[i], x[k]] += weight
            occupied += weight * full
            for m, (in_motion, ignore, stuff_mask) in enumerate(queries):
                counted = covered & np.array([label[j] not in ignore for j in range(cells)])
                hit = bool((counted & in_motion).any() or (stuff & stuff_mask).any())
                collision[m] += weight * hit
                for i, h in enumerate(x):
                    outcome[m][i][h, int(hit)] += weight
    return {
        "marginals": [m / total for m in marginals],
        "joints": {key: joint / total for key, joint in joints.items()},
        "occupancy": occupied / total,
        "collision": collision / total,
        "contact": [[o / total for o in per_motion] for per_motion in outcome],
        "total": total,
    }


def information_gain_bits(table: np.ndarray) -> float:
    """Mutual information, in bits, of a joint table (H, 2) P(x_k = h, outcome)."""

    def entropy(values):
        values = values[values > 0]
        return float(-(values * np.log2(values)).sum())

    return entropy(table.sum(axis=1)) + entropy(table.sum(axis=0)) - entropy(table.reshape(-1))


def assert_agrees_with_enumeration(posterior, reference, queries, tolerance):
    """The posterior's marginals, joints, cell occupancy and its queries' values (collision probability,
    information gain) against :func:`brute_force_contact`'s ``reference`` for the same ``queries``."""
    for i in range(len(posterior.objects)):
        np.testing.assert_allclose(posterior.objects[i].probabilities, reference["marginals"][i], atol=tolerance)
    for (i, k), joint in reference["joints"].items():
        np.testing.assert_allclose(posterior.joint(i, k), joint, atol=tolerance)
    np.testing.assert_allclose(posterior.occupancy.reshape(-1), reference["occupancy"], atol=tolerance)
    for m, query in enumerate(queries):
        motion, ignore, stuff = query if isinstance(query, tuple) else (query, (), None)
        value = collision_probability(posterior, np.array(motion), ignore_objects=ignore, stuff_cells=stuff)
        assert abs(value - reference["collision"][m]) <= tolerance, (query, value, reference["collision"][m])
        if ignore:
            continue
        for i in range(len(posterior.objects)):
            gain = expected_information_gain(posterior, np.array(motion), i, stuff_cells=stuff)
            assert abs(gain - information_gain_bits(reference["contact"][m][i])) <= tolerance, (query, i)
