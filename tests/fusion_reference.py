"""A deliberately naive reference for fusion: enumerate the generative model.

Every joint object state x and every labelled cell state m (each cell free,
'stuff', or one object's label) is enumerated explicitly. Cells in a footprint
hold that object's label; two labels in one cell are impossible; every other
cell holds stuff with probability psi. The grid's evidence w_j enters as the
likelihood ratio P(w_j | occupied) / P(w_j | free) = odds(p_j) / odds(psi).
Only for tiny worlds; used by the tests to check ``drake_belief.fuse``.
"""

from __future__ import annotations

import itertools

import numpy as np


def brute_force_posterior(footprints_per_object, priors_per_object, p, psi):
    """Exact P(x | z, w), P(x_0, x_1 | z, w), P(m_j = object i) and P(m_j occupied).

    Args:
        footprints_per_object: per object, a list of sets of cell indices.
        priors_per_object: per object, filter probabilities (normalised).
        p: (C,) grid probabilities p_j (in [0, 1), i.e. no certain occupancy).
        psi: prior occupancy.

    Returns:
        dict with 'marginals' (list of arrays), 'joint01' (or None), 'overlap'
        (list of (C,) arrays), 'occupancy' ((C,) array), 'total' (normaliser).
    """
    p = np.asarray(p, dtype=np.float64)
    cells = p.shape[0]
    odds_psi = psi / (1 - psi)
    ratio = (p / (1 - p)) / odds_psi  # P(w_j | occupied) / P(w_j | free)
    objects = len(footprints_per_object)
    sizes = [len(f) for f in footprints_per_object]
    marginals = [np.zeros(n) for n in sizes]
    joint01 = np.zeros((sizes[0], sizes[1])) if objects >= 2 else None
    overlap = [np.zeros(cells) for _ in range(objects)]
    occupied = np.zeros(cells)
    total = 0.0
    stuff_states = list(itertools.product([False, True], repeat=cells))
    for x in itertools.product(*[range(n) for n in sizes]):
        weight_x = 1.0
        for i, h in enumerate(x):
            weight_x *= priors_per_object[i][h]
        if weight_x == 0.0:
            continue
        label = [None] * cells
        impossible = False
        for i, h in enumerate(x):
            for j in footprints_per_object[i][h]:
                if label[j] is not None:
                    impossible = True
                label[j] = i
        if impossible:
            continue
        for stuff in stuff_states:
            weight = weight_x
            for j in range(cells):
                if label[j] is not None:
                    if stuff[j]:
                        weight = 0.0  # a labelled cell is not also 'stuff': count each m once
                        break
                    weight *= ratio[j]
                elif stuff[j]:
                    weight *= psi * ratio[j]
                else:
                    weight *= 1 - psi
            if weight == 0.0:
                continue
            total += weight
            for i, h in enumerate(x):
                marginals[i][h] += weight
            if joint01 is not None:
                joint01[x[0], x[1]] += weight
            for j in range(cells):
                if label[j] is not None:
                    overlap[label[j]][j] += weight
                    occupied[j] += weight
                elif stuff[j]:
                    occupied[j] += weight
    return {
        "marginals": [m / total for m in marginals],
        "joint01": None if joint01 is None else joint01 / total,
        "overlap": [o / total for o in overlap],
        "occupancy": occupied / total,
        "total": total,
    }
