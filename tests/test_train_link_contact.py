"""The train demo with ``--contact link``: the arm knows which link touched, not where (slow end-to-end runs).

With two cars the hand touches the second car in the board's shadow; the occupancy filter keeps one contact
set (the hand's cells minus the swept ones) and fusion conditions on it exactly. Every cell of that set is
unobserved, so how well stuff explains the contact is the contact stuff prior's (BeliefFusion's
``contact_stuff_density``, one untracked lump per cubic metre: 8e-6 per 2 cm cell, some 400 cells give 0.003):
the sweep settles two cars. With the literal model (the grid's prior 0.5 in those cells) the contact cannot
move P(one car) below 1/3 (the bound in docs/design.md, "Link contacts"). With one car the sweep makes no
contact and settles one car, as with contact points.
"""

from __future__ import annotations

import pytest

from drake_belief.systems.scenes.train_run import run_train_scenario


@pytest.mark.slow
def test_link_contacts_settle_two_cars_by_the_sweep():
    two = run_train_scenario(cars=2, strategy="sweep", contact="link", verbose=False)
    assert two.contact and two.consistent
    assert two.sensors is not None and two.sensors["contact"] == "link" and len(two.sensors["contact_sets"]) == 1
    assert two.p_one_car_final <= 0.05
    one = run_train_scenario(cars=1, strategy="sweep", contact="link", verbose=False)
    assert not one.contact and one.consistent and one.p_one_car_final > 0.95
    assert one.sensors is not None and one.sensors["contact_sets"] == []


@pytest.mark.slow
def test_link_contacts_settle_two_cars_at_a_random_pose():
    two = run_train_scenario(cars=2, strategy="sweep", seed=3, contact="link", verbose=False)
    assert two.contact and two.consistent and two.p_one_car_final <= 0.05
