"""The sweep planner on objects of its own: passes in the object's frame, heights from the hand's geometry and the
question's mass, truncation before what was seen occupied, the pass's end kept, and why no pass was found."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydrake.geometry import Box, Capsule, Cylinder, Ellipsoid, Sphere
from pydrake.math import RotationMatrix

from drake_belief import ObjectBelief, OccupancyGrid, VoxelGrid, fuse
from drake_belief.systems.motion import RobotCellQuery
from drake_belief.systems.options import SweepOptions
from drake_belief.systems.scenes import PANDA_HOME_POSITIONS
from drake_belief.systems.sweep import plan_disambiguating_sweep
from drake_belief.systems.sweep_candidates import (
    SQRT3_2,
    cleared_share,
    hand_extent,
    object_yaw,
    pass_heights,
    pass_waypoints,
    rank_passes,
    weighted_quantiles,
)

HOME = PANDA_HOME_POSITIONS
RESOLUTION = 0.02


@pytest.fixture(scope="module")
def query(panda_robot_diagram):
    diagram, instance = panda_robot_diagram
    grid = VoxelGrid((25, 30, 10), RESOLUTION, (0.25, -0.3, 0.0))
    return RobotCellQuery(diagram, [instance], grid)


def in_box(grid, centre, yaw, half):
    """bool grid.shape: cells whose centre lies in the box (x, y half sizes ``half[:2]``, z from 0 to half[2])."""
    c = grid.cell_centers().reshape(-1, 3)
    d = c[:, :2] - np.asarray(centre[:2])
    along = d @ [math.cos(yaw), math.sin(yaw)]
    across = d @ [-math.sin(yaw), math.cos(yaw)]
    mask = (np.abs(along) <= half[0]) & (np.abs(across) <= half[1]) & (c[:, 2] <= half[2])
    return mask.reshape(grid.shape)


def two_part_object(grid, *, yaw, body_length, extra_length, width, height, jitter=(0.0, 0.01, -0.01)):
    """A posterior of one object of two types: its body alone (type 0), or the body and an extra part along its
    axis (type 1), a few poses each; the grid saw the body's cells occupied and the rest free, but for the cells
    where the extra part would be (unobserved). Returns (posterior, body cells, extra cells)."""
    e = np.array([math.cos(yaw), math.sin(yaw)])
    centre = np.array([0.45, 0.0])
    footprints, labels = [], []
    for k, shift in enumerate(jitter):
        body_centre = centre + shift * e
        body = in_box(grid, body_centre, yaw, (body_length / 2, width / 2, height))
        extra = in_box(
            grid, body_centre + (body_length + extra_length) / 2 * e, yaw, (extra_length / 2, width / 2, height)
        )
        footprints += [np.flatnonzero(body), np.flatnonzero(body | extra)]
        labels += [(0, k), (1, k)]
    body = in_box(grid, centre, yaw, (body_length / 2, width / 2, height))
    shadow = in_box(
        grid,
        centre + (body_length + extra_length) / 2 * e,
        yaw,
        ((extra_length + 0.04) / 2, width / 2 + 0.02, height + 0.02),
    )
    occupancy = OccupancyGrid(grid, prior=0.5)
    unseen = shadow & ~body
    occupancy.set_probabilities(np.where(body, 0.97, np.where(unseen, 0.5, 0.12)), observed=~unseen)
    belief = ObjectBelief(footprints, np.ones(len(footprints)), labels=labels, name="object")
    return fuse([belief], occupancy), body, shadow & ~body


def type_of(label):
    return label[0]


def test_pass_waypoints_include_the_end_and_are_at_most_the_spacing_apart():
    start, end = np.array([0.0, 0.0, 0.1]), np.array([0.1, 0.0, 0.1])
    for spacing in (0.05, 0.03, 0.2, 0.1):
        points = pass_waypoints(start, end, spacing)
        np.testing.assert_allclose(points[0], start)
        np.testing.assert_allclose(points[-1], end)
        steps = np.linalg.norm(np.diff(points, axis=0), axis=1)
        assert len(points) >= 2 and steps.max() <= spacing + 1e-12
        np.testing.assert_allclose(steps, steps[0])
    # np.arange's pass of a 10 cm region at 3 cm spacing stopped at 9 cm; this one reaches 10 cm.
    assert np.linalg.norm(pass_waypoints(start, end, 0.03)[-1] - start) == pytest.approx(0.1)


def test_weighted_quantiles_equal_the_repeated_sample_quantiles():
    rng = np.random.default_rng(0)
    values = rng.integers(0, 6, 40).astype(float)
    counts = rng.integers(1, 4, 40)
    repeated = np.sort(np.repeat(values, counts))
    for q in (0.0, 0.1, 0.25, 0.5, 0.75, 0.9, 1.0):
        reference = repeated[max(0, math.ceil(q * repeated.size) - 1)]
        assert weighted_quantiles(values, counts.astype(float), [q])[0] == reference, q


def brute_support(shape, R, p, u):
    """max u . x over points sampled densely on the shape's surface (the reference of the support function)."""
    rng = np.random.default_rng(1)
    n = rng.normal(size=(20000, 3))
    n /= np.linalg.norm(n, axis=1)[:, None]
    if isinstance(shape, Sphere):
        points = shape.radius() * n
    elif isinstance(shape, Ellipsoid):
        points = n * [shape.a(), shape.b(), shape.c()]
    elif isinstance(shape, Box):
        points = np.sign(n) * 0.5 * np.array([shape.width(), shape.depth(), shape.height()])
    else:
        z = np.linspace(-0.5, 0.5, 41) * shape.length()
        angle = np.linspace(0, 2 * math.pi, 181)
        ring = np.stack([np.cos(angle), np.sin(angle)], axis=1) * shape.radius()
        points = np.array([[x, y, zz] for zz in z for x, y in ring])
        if isinstance(shape, Capsule):
            caps = shape.radius() * n
            caps[:, 2] += np.sign(caps[:, 2]) * 0.5 * shape.length()
            points = np.concatenate([points, caps])
        else:
            disc = np.array(
                [
                    [r * math.cos(a), r * math.sin(a), s * 0.5 * shape.length()]
                    for r in np.linspace(0, shape.radius(), 11)
                    for a in angle[::6]
                    for s in (-1, 1)
                ]
            )
            points = np.concatenate([points, disc])
    return float(np.max((points @ R.T + p) @ u))


@pytest.mark.parametrize(
    "shape", [Sphere(0.05), Capsule(0.03, 0.1), Cylinder(0.04, 0.12), Box(0.1, 0.04, 0.06), Ellipsoid(0.03, 0.05, 0.02)]
)
def test_hand_extent_support_equals_sampled_points(shape):
    from drake_belief.systems import sweep_candidates

    R = RotationMatrix.MakeXRotation(0.7).multiply(RotationMatrix.MakeZRotation(0.3)).matrix()
    p = np.array([0.01, -0.02, 0.03])
    for u in ([0, 0, -1.0], [1.0, 0, 0], [0, 0.6, 0.8]):
        u = np.asarray(u)
        exact = sweep_candidates._support(shape, R, p, u)  # noqa: SLF001 (the fast path against its reference)
        assert exact == pytest.approx(brute_support(shape, R, p, u), abs=2e-3)
        assert exact >= brute_support(shape, R, p, u) - 1e-9


def test_the_panda_hands_extent_comes_from_its_collision_geometry(query):
    plant = query.plant
    extent = hand_extent(
        plant,
        query.scene_graph,
        plant.GetFrameByName("panda_hand"),
        RotationMatrix(np.column_stack([[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]])),
    )
    # panda_hand: a 5 cm cylinder along its y axis (turned 1.57 rad, not pi/2), 3 cm below the frame, end spheres.
    np.testing.assert_allclose(extent.below, (-0.02, 0.08), atol=1e-4)
    np.testing.assert_allclose(extent.along, (0.05, 0.05), atol=1e-4)
    np.testing.assert_allclose(extent.across, (0.125, 0.125), atol=1e-4)


def test_pass_heights_put_the_hands_inside_band_at_the_masss_quantiles(query):
    grid = query.grid
    plant = query.plant
    extent = hand_extent(
        plant,
        query.scene_graph,
        plant.GetFrameByName("panda_hand"),
        RotationMatrix(np.column_stack([[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]])),
    )
    mass = np.zeros(grid.shape)
    mass[10, 10, 1:4] = 1.0  # layers at 3, 5 and 7 cm
    heights = pass_heights(grid, mass, extent, (0.5, 1.0))
    depth = extent.below[1] - SQRT3_2 * RESOLUTION
    np.testing.assert_allclose(heights, [0.05 + depth, 0.07 + depth])


@pytest.mark.parametrize("yaw", [0.0, 0.6, -1.1])
def test_object_yaw_is_the_principal_axis(yaw):
    grid = VoxelGrid((40, 40, 2), 0.01, (-0.2, -0.2, 0.0))
    mask = in_box(grid, (0.0, 0.0), yaw, (0.15, 0.03, 0.02)).reshape(-1)
    centres = grid.cell_centers().reshape(-1, 3)[mask, :2]
    found = object_yaw(centres, np.ones(centres.shape[0]))
    assert abs(math.remainder(found - yaw, math.pi)) < 0.05


def test_cleared_share_equals_counting_hypotheses(query):
    posterior, _, extra = two_part_object(
        query.grid, yaw=0.3, body_length=0.1, extra_length=0.08, width=0.06, height=0.06
    )
    rng = np.random.default_rng(2)
    region = rng.random(query.grid.shape) < 0.5
    for _ in range(5):
        cells = rng.random(query.grid.shape) < 0.02
        belief = posterior.objects[0].belief
        p = np.asarray(posterior.objects[0].probabilities)
        shares = {}
        for t in (0, 1):
            members = [h for h, label in enumerate(belief.labels) if label[0] == t]
            hit = [h for h in members if np.any((cells & region).reshape(-1)[belief.footprint(h)])]
            shares[t] = p[hit].sum() / p[members].sum()
        assert cleared_share(posterior, 0, type_of, cells, region) == pytest.approx(max(shares.values()))


@pytest.mark.parametrize(
    "yaw, body_length, extra_length",
    [(0.0, 0.10, 0.08), (0.5, 0.10, 0.08), (-0.9, 0.14, 0.06)],
)
def test_a_pass_settles_an_object_of_another_shape_and_yaw(query, yaw, body_length, extra_length):
    posterior, body, extra = two_part_object(
        query.grid, yaw=yaw, body_length=body_length, extra_length=extra_length, width=0.06, height=0.06
    )
    plan = plan_disambiguating_sweep(
        posterior, query, HOME, hand_frame="panda_hand", key=type_of, options=SweepOptions(start_time=0.5)
    )
    assert abs(math.remainder(plan.object_yaw - yaw, math.pi)) < 0.1
    best = plan.best
    assert best is not None, plan.reason
    assert plan.reason is None and best.rejected is None and best.cleared >= 0.9
    assert best.risk <= 0.05 and best.known_contact <= 0.05 and best.gain > 0.5
    pass_yaw = plan.object_yaw if best.direction == "along" else plan.object_yaw + math.pi / 2
    assert abs(math.remainder(best.yaw - pass_yaw, math.pi)) < 1e-9  # in the object's frame
    # The hand follows the kept waypoints, its end included, and the pass lasts at least the minimum.
    plant = query.plant
    context = plant.CreateDefaultContext()
    times = best.trajectory.get_segment_times()
    pass_times = times[3 : 3 + best.kept]
    assert pass_times[-1] - pass_times[0] >= SweepOptions().min_pass_duration - 1e-9
    for t, waypoint in zip(pass_times, best.pass_waypoints):
        plant.SetPositions(context, best.trajectory.value(t).reshape(-1))
        np.testing.assert_allclose(
            plant.GetFrameByName("panda_hand").CalcPoseInWorld(context).translation(), waypoint, atol=2e-3
        )
    # Not an evaluated candidate's gain was computed on anything but the posterior given.
    assert all(c.gain <= 1.0 + 1e-9 for c in plan.candidates)


def test_a_pass_into_what_is_seen_occupied_is_shortened_not_dropped(query):
    posterior, body, extra = two_part_object(
        query.grid, yaw=0.0, body_length=0.1, extra_length=0.08, width=0.06, height=0.06
    )
    options = SweepOptions(start_time=0.5, directions=("along",))
    plan = plan_disambiguating_sweep(posterior, query, HOME, hand_frame="panda_hand", key=type_of, options=options)
    best = plan.best
    assert best is not None, plan.reason
    # Along the object, the pass runs from the extra part's free end towards the body and stops before it.
    assert best.truncated is not None and 2 <= best.kept < len(best.waypoints)
    assert best.known_contact <= 0.05
    own, _ = query.cells_at(HOME)
    touched = query.motion_cells(best.trajectory).touched & ~own
    assert not np.any(touched & body)
    # Without truncation the same line runs into the body: it is rejected, not shortened.
    untruncated = plan_disambiguating_sweep(
        posterior,
        query,
        HOME,
        hand_frame="panda_hand",
        key=type_of,
        options=SweepOptions(start_time=0.5, directions=("along",), truncate=False),
    )
    same = [
        c
        for c in untruncated.candidates
        if c.evaluated and np.allclose(c.waypoints, best.waypoints) and c.height == best.height
    ]
    assert same and same[0].kept == len(best.waypoints) and same[0].rejection == "known contact"


def test_no_pass_says_why(query):
    posterior, body, extra = two_part_object(
        query.grid, yaw=0.0, body_length=0.1, extra_length=0.08, width=0.06, height=0.06
    )
    # The same question for one type only: nothing disagrees.
    belief = posterior.objects[0].belief
    one = ObjectBelief([belief.footprint(0)], [1.0], labels=[(0, 0)])
    plan = plan_disambiguating_sweep(
        fuse([one], posterior_grid(posterior)), query, HOME, hand_frame="panda_hand", key=type_of
    )
    assert plan.best is None and plan.trajectory is None and "disagree on no cell" in plan.reason
    # Every pass far too short to be kept: the reason counts the rejections by kind.
    plan = plan_disambiguating_sweep(
        posterior, query, HOME, hand_frame="panda_hand", key=type_of, options=SweepOptions(min_pass_length=1.0)
    )
    assert plan.best is None and plan.reason.startswith("all ") and "short" in plan.reason
    assert all(c.rejection == "short" for c in plan.candidates if c.evaluated)


def posterior_grid(posterior):
    occupancy = OccupancyGrid(posterior.grid, prior=0.5)
    occupancy.set_probabilities(posterior.evidence_probabilities(), observed=posterior.observed)
    return occupancy


def test_a_pass_clearing_too_little_is_taken_only_when_none_clears_more():
    rng = np.random.default_rng(3)
    for _ in range(200):
        n = int(rng.integers(1, 6))
        cleared = list(rng.choice([0.2, 0.5, 0.89, 0.9, 0.95, 1.0], n))
        rates = list(rng.random(n))
        order = rank_passes(cleared, rates, 0.9)
        # The reference: the best rate among the passes clearing >= 0.9, else among those clearing the most.
        good = [k for k in range(n) if cleared[k] >= 0.9] or [k for k in range(n) if cleared[k] == max(cleared)]
        assert order and order[0] == max(good, key=lambda k: rates[k])
        assert sorted(order) == sorted(good)
    assert rank_passes([], [], 0.9) == []
