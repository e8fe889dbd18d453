"""Brute-force reference for the planning queries: enumerate the generative model with a contact bit.

The same model as ``fusion_reference.brute_force_posterior`` (every joint object
state x and every labelled cell state m; stuff with probability psi a priori,
the grid's evidence as a likelihood ratio), with one more variable: the
outcome of a sweep through a cell set C, contact when some cell of C holds an
object's label or stuff. Only for tiny worlds.
"""

from __future__ import annotations

import itertools

import numpy as np


def brute_force_sweep(footprints_per_object, priors_per_object, p, psi, cells, keys=None, ignore=(), stuff_cells=None):
    """Exact P(contact) and, per object, P(key(x_i), contact) by enumeration.

    Args:
        footprints_per_object: per object, a list of sets of cell indices.
        priors_per_object: per object, filter probabilities (normalised).
        p: (C,) grid probabilities (in [0, 1)); psi: the prior.
        cells: the swept cell set (a set of flat indices).
        keys: per object, the class of each hypothesis (default: the hypothesis).
        ignore: objects whose labels do not count as contact.
        stuff_cells: cells where stuff counts as contact (default: all of ``cells``).

    Returns:
        dict with 'contact' (P(contact)), 'tables' (per object an array
        (classes, 2): P(class, no contact), P(class, contact)), 'gains' (per
        object, the mutual information in bits) and 'marginals'.
    """
    p = np.asarray(p, dtype=np.float64)
    count = p.shape[0]
    stuff_cells = set(range(count)) if stuff_cells is None else set(stuff_cells)
    ratio = (p / (1 - p)) / (psi / (1 - psi))
    sizes = [len(f) for f in footprints_per_object]
    if keys is None:
        keys = [list(range(n)) for n in sizes]
    class_count = [max(k) + 1 for k in keys]
    tables = [np.zeros((c, 2)) for c in class_count]
    marginals = [np.zeros(n) for n in sizes]
    total = 0.0
    contact_weight = 0.0
    stuff_states = list(itertools.product([False, True], repeat=count))
    for x in itertools.product(*[range(n) for n in sizes]):
        weight_x = 1.0
        for i, h in enumerate(x):
            weight_x *= priors_per_object[i][h]
        if weight_x == 0.0:
            continue
        label = [None] * count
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
            for j in range(count):
                if label[j] is not None:
                    if stuff[j]:
                        weight = 0.0
                        break
                    weight *= ratio[j]
                elif stuff[j]:
                    weight *= psi * ratio[j]
                else:
                    weight *= 1 - psi
            if weight == 0.0:
                continue
            contact = any(
                (label[j] is not None and label[j] not in ignore) or (stuff[j] and j in stuff_cells) for j in cells
            )
            total += weight
            contact_weight += weight if contact else 0.0
            for i, h in enumerate(x):
                tables[i][keys[i][h], int(contact)] += weight
                marginals[i][h] += weight
    tables = [t / total for t in tables]
    gains = []
    for table in tables:
        outer = table.sum(axis=1, keepdims=True) * table.sum(axis=0, keepdims=True)
        positive = table > 0
        gains.append(float((table[positive] * np.log2(table[positive] / outer[positive])).sum()))
    return {
        "contact": contact_weight / total,
        "tables": tables,
        "gains": gains,
        "marginals": [m / total for m in marginals],
    }
