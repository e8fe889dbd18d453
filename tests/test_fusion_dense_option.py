"""BeliefFusion's per-object dense pose option (``dense_objects``) against the core dense fusion."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drake_belief import DensePoseBelief, OccupancyGrid, VoxelGrid, fuse
from drake_belief._typed_dense import object_type_templates, wrapped_normal_weights
from drake_belief.dense import gaussian_pose_prior, valid_anchors
from drake_belief.errors import InvalidGeometryError, InvalidParameterError
from drake_belief.footprints import boxes_footprint
from drake_belief.objects import BoxPart, ObjectSpec, ObjectType
from drake_belief.poses import circular_mean_pose, pose_to_matrix, wrap_angle
from drake_belief.systems import BeliefFusion
from drake_belief.systems.fusion_system import DensePoseOptions
from drake_belief.systems.messages import ObjectBeliefMessage, OccupancyMessage

CAR = (0.10, 0.06, 0.06)
GRID = VoxelGrid((30, 20, 10), 0.02, (0.0, 0.0, 0.0))  # 0.6 x 0.4 x 0.2 m
SMALL = VoxelGrid((16, 12, 5), 0.02, (0.013, -0.007, 0.0))  # for the explicit-hypothesis comparison


def train_spec(name="train"):
    one = ObjectType("one car", (BoxPart(CAR),))
    two = ObjectType("two cars", (BoxPart(CAR), BoxPart(CAR, pose_to_matrix([-0.12, 0.0, 0.0, 0.0]))))
    return ObjectSpec(name, (one, two), (0.5, 0.5))


def small_spec():
    # Two types of few cells: a 2x1x1 bar and an L of three boxes (asymmetric, so every yaw bin differs).
    bar = ObjectType("bar", (BoxPart((0.04, 0.02, 0.02)),))
    cube = (0.02, 0.02, 0.02)
    ell = ObjectType(
        "ell",
        (
            BoxPart((0.04, 0.02, 0.02)),
            BoxPart(cube, pose_to_matrix([0.0, 0.03, 0, 0])),
            BoxPart(cube, pose_to_matrix([-0.03, 0.0, 0.02, 0.3])),
        ),
    )
    return ObjectSpec("toy", (bar, ell), (0.4, 0.6))


def gaussians(spec, mean, std, type_probabilities=None):
    count = len(spec.types)
    covariance = np.diag(np.asarray(std, dtype=float) ** 2)
    probabilities = np.full(count, 1.0 / count) if type_probabilities is None else np.asarray(type_probabilities)
    return probabilities, np.tile(np.asarray(mean, dtype=float), (count, 1)), np.tile(covariance, (count, 1, 1))


def message(specs, entries):
    return ObjectBeliefMessage(
        tuple(specs),
        [e[0] for e in entries],
        [e[1] for e in entries],
        [e[2] for e in entries],
        np.ones(len(specs), dtype=np.int64),
    )


def evaluate(dut, object_belief, occupancy, robot_cells=None):
    context = dut.CreateDefaultContext()
    robot = np.zeros(occupancy.grid.shape, dtype=bool) if robot_cells is None else robot_cells
    dut.get_object_belief_input_port().FixValue(context, object_belief)
    dut.get_occupancy_input_port().FixValue(context, OccupancyMessage(occupancy, robot))
    return (
        dut.get_object_posterior_output_port().Eval(context),
        dut.get_occupancy_posterior_output_port().Eval(context),
        dut.EvalFusion(context).posterior,
    )


def random_occupancy(grid, seed, prior=0.3):
    rng = np.random.default_rng(seed)
    occupancy = OccupancyGrid(grid, prior=prior)
    probabilities = np.where(rng.random(grid.shape) < 0.5, rng.uniform(0.05, 0.95, grid.shape), prior)
    occupancy.set_probabilities(probabilities, observed=probabilities != prior)
    return occupancy


def hand_built_belief(spec, grid, yaw_bins, probabilities, means, covariances, support_stddevs=5.0):
    """The dense belief from the core pieces, the yaw weights written out (narrow yaw: one wrap suffices)."""
    templates, centers, yaws = object_type_templates(spec.types, grid.resolution, yaw_bins)
    cell_centres = grid.origin + (np.argwhere(np.ones(grid.shape, dtype=bool)) + 0.5) * grid.resolution
    priors = []
    for t in range(len(spec.types)):
        bins = slice(t * yaw_bins, (t + 1) * yaw_bins)
        sigma_yaw = math.sqrt(covariances[t][3, 3])
        sigma = np.sqrt(np.diag(covariances[t])[:3])
        weights = np.exp(-0.5 * (wrap_angle(yaws - means[t][3]) / sigma_yaw) ** 2)
        prior = gaussian_pose_prior(
            templates[bins], grid, means[t][:3], sigma, centers=centers[bins], orientation_weights=weights
        )
        if support_stddevs is not None:
            for k, b in enumerate(range(t * yaw_bins, (t + 1) * yaw_bins)):
                distances = np.sum(((cell_centres + centers[b] - means[t][:3]) / sigma) ** 2, axis=1)
                prior[k][(distances > support_stddevs**2).reshape(grid.shape)] = 0.0
            prior /= prior.sum()
        priors.append(probabilities[t] * prior)
    return DensePoseBelief(templates, np.concatenate(priors), name=spec.name), centers, yaws


def test_templates_are_the_voxelised_boxes_at_every_bin_and_anchor():
    """Each (type, yaw) template placed at an anchor is the type's boxes voxelised at the pose it stands for."""
    for spec in (train_spec(), small_spec()):
        grid = GRID if spec.name == "train" else SMALL
        templates, centers, yaws = object_type_templates(spec.types, grid.resolution, 8)
        assert templates.shape[0] == len(spec.types) * 8
        valid = valid_anchors(templates, grid.shape)
        rng = np.random.default_rng(3)
        for b in range(templates.shape[0]):
            object_type = spec.types[b // 8]
            anchors = np.argwhere(valid[b])
            for anchor in anchors[rng.choice(anchors.shape[0], 4, replace=False)]:
                position = grid.origin + (anchor + 0.5) * grid.resolution + centers[b]
                expected = boxes_footprint(
                    grid,
                    [p.size for p in object_type.parts],
                    [p.X_OB for p in object_type.parts],
                    pose_to_matrix([*position, yaws[b % 8]]),
                )
                cells = np.argwhere(templates[b]) + anchor
                np.testing.assert_array_equal(np.sort(np.ravel_multi_index(cells.T, grid.shape)), np.sort(expected))


def test_axis_aligned_box_covers_exactly_its_cells():
    templates, _, _ = object_type_templates(train_spec().types, GRID.resolution, 4)
    assert [int(templates[b].sum()) for b in range(8)] == [45] * 4 + [90] * 4


def test_wrapped_normal_weights_match_a_long_wrap_sum():
    yaws = 2 * np.pi * np.arange(16) / 16
    for mean, variance in ((0.3, 0.01), (-3.0, 2.0), (1.0, 40.0)):
        sigma = math.sqrt(variance)
        direct = sum(np.exp(-0.5 * ((yaws - mean + 2 * np.pi * n) / sigma) ** 2) for n in range(-60, 61))
        np.testing.assert_allclose(wrapped_normal_weights(yaws, mean, variance), direct / direct.max(), rtol=1e-12)


def test_outputs_equal_core_fuse_on_the_hand_built_belief():
    spec = train_spec()
    entry = gaussians(spec, [0.3, 0.2, 0.05, 0.4], (0.04, 0.03, 0.01, 0.3), (0.3, 0.7))
    occupancy = random_occupancy(GRID, 1)
    robot = np.zeros(GRID.shape, dtype=bool)
    robot[:3] = True
    dut = BeliefFusion([spec], GRID, dense_objects={"train": DensePoseOptions(yaw_bins=8)})
    objects, cells, posterior = evaluate(dut, message([spec], [entry]), occupancy, robot)

    belief, centers, yaws = hand_built_belief(spec, GRID, 8, *entry)
    np.testing.assert_allclose(posterior.objects[0].belief.prior, belief.prior, rtol=1e-10, atol=1e-300)
    reference = fuse([belief], occupancy, robot_cells=robot)
    probabilities = reference.objects[0].probabilities
    np.testing.assert_allclose(posterior.objects[0].probabilities, probabilities, rtol=1e-9, atol=1e-15)
    assert objects.consistent and cells.consistent
    assert objects.sample_poses[0].shape == (0, 4) and objects.sample_types[0].shape == (0,)
    assert objects.sample_weights[0].shape == (0,)
    type_probabilities = probabilities.reshape(2, -1).sum(axis=1)
    np.testing.assert_allclose(objects.type_probabilities[0], type_probabilities, rtol=1e-9)
    np.testing.assert_allclose(cells.occupied, reference.occupancy, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(cells.object_cells[0], reference.overlap(0), rtol=1e-6, atol=1e-7)
    # Per-type cell maps: each type's bins as a belief of its own, fused -> its overlap, scaled by the type's mass.
    for t in range(2):
        bins = slice(t * 8, (t + 1) * 8)
        alone = DensePoseBelief(belief.templates[bins], probabilities[bins])
        expected = fuse([alone], OccupancyGrid(GRID, prior=0.3)).overlap(0) * type_probabilities[t]
        np.testing.assert_allclose(cells.object_type_cells[0][t], expected, rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(cells.object_type_cells[0].sum(axis=0), cells.object_cells[0], atol=1e-6)
    # Mean poses: the explicit weighted means over every (bin, anchor) pose.
    anchors = np.argwhere(np.ones(GRID.shape, dtype=bool))
    centres = GRID.origin + (anchors + 0.5) * GRID.resolution
    for t in range(2):
        poses, weights = [], []
        for b in range(t * 8, (t + 1) * 8):
            poses.append(np.column_stack([centres + centers[b], np.full(len(anchors), yaws[b % 8])]))
            weights.append(probabilities[b].reshape(-1))
        poses, weights = np.concatenate(poses), np.concatenate(weights)
        np.testing.assert_allclose(
            objects.type_mean_poses[0][t], circular_mean_pose(poses, weights / weights.sum()), atol=1e-9
        )


def test_type_probabilities_equal_the_explicit_hypothesis_form():
    spec = small_spec()
    entry = gaussians(spec, [0.17, 0.11, 0.03, -0.5], (0.05, 0.04, 0.02, 1.5), (0.4, 0.6))
    occupancy = random_occupancy(SMALL, 2)
    dut = BeliefFusion([spec], SMALL, dense_objects={"toy": DensePoseOptions(yaw_bins=6)})
    objects, cells, posterior = evaluate(dut, message([spec], [entry]), occupancy)
    belief = posterior.objects[0].belief
    explicit = belief.to_object_belief()
    direct = fuse([explicit], occupancy)
    weights = direct.objects[0].probabilities
    types = np.array([label[0] // 6 for label in explicit.labels])
    np.testing.assert_allclose(
        objects.type_probabilities[0], np.bincount(types, weights=weights, minlength=2), rtol=1e-9, atol=1e-12
    )
    assert not np.allclose(objects.type_probabilities[0], entry[0], atol=1e-3)  # the grid moved them
    # Per-type cell maps: the direct sum of each hypothesis's probability over its cells.
    expected = np.zeros((2, SMALL.num_cells))
    for h in range(explicit.num_hypotheses):
        cells_h = explicit.footprint_indices[explicit.footprint_offsets[h] : explicit.footprint_offsets[h + 1]]
        expected[types[h], cells_h] += weights[h]
    np.testing.assert_allclose(cells.object_type_cells[0].reshape(2, -1), expected, rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(cells.occupied, direct.occupancy, rtol=1e-9, atol=1e-12)


def test_a_sampled_object_beside_a_dense_one_keeps_its_samples():
    specs = [train_spec("near"), train_spec("far")]
    entries = [
        gaussians(specs[0], [0.2, 0.1, 0.05, 0.0], (0.005, 0.005, 0.001, 0.02)),
        gaussians(specs[1], [0.45, 0.3, 0.05, 0.0], (0.03, 0.02, 0.01, 0.2)),
    ]
    occupancy = random_occupancy(GRID, 4)
    plain = evaluate(BeliefFusion(specs, GRID, num_samples=16), message(specs, entries), occupancy)
    mixed = evaluate(
        BeliefFusion(specs, GRID, num_samples=16, dense_objects={"far": DensePoseOptions(4)}),
        message(specs, entries),
        occupancy,
    )
    np.testing.assert_array_equal(mixed[0].sample_poses[0], plain[0].sample_poses[0])
    # Sampled, 16 per type of the two (or a multiple, where the adapted set grew: SamplingOptions.max_sample_factor).
    assert mixed[0].sample_poses[1].shape == (0, 4) and plain[0].sample_poses[1].shape[0] in (32, 64, 96, 128)
    # The two objects never touch (far apart), so the sampled one's posterior is unchanged.
    np.testing.assert_allclose(mixed[0].sample_weights[0], plain[0].sample_weights[0], rtol=1e-12)
    np.testing.assert_allclose(mixed[1].object_cells[0], plain[1].object_cells[0], atol=1e-7)
    # The dense object's support is cut at 5 standard deviations: it is fused alone, exactly (fuse_dense).
    assert [tuple(g) for g in mixed[2].groups] == [(0,), (1,)]
    whole = evaluate(
        BeliefFusion(specs, GRID, num_samples=16, dense_objects={"far": DensePoseOptions(4, support_stddevs=None)}),
        message(specs, entries),
        occupancy,
    )
    assert [tuple(g) for g in whole[2].groups] == [(0, 1)]


def test_inconsistent_evidence_reports_the_dense_prior():
    spec = train_spec()
    occupancy = OccupancyGrid(GRID, prior=0.3)
    occupancy.set_probabilities(np.zeros(GRID.shape))
    dut = BeliefFusion([spec], GRID, dense_objects={"train": DensePoseOptions(yaw_bins=4)})
    objects, cells, posterior = evaluate(
        dut, message([spec], [gaussians(spec, [0.3, 0.2, 0.05, 0], [0.05] * 4)]), occupancy
    )
    assert not objects.consistent and not cells.consistent and objects.message
    np.testing.assert_allclose(objects.type_probabilities[0], [0.5, 0.5], rtol=1e-12)
    np.testing.assert_allclose(posterior.objects[0].probabilities, posterior.objects[0].belief.prior)


def test_free_space_settles_the_type():
    """A coarse Gaussian on the engine; the cells behind it seen free: the second car cannot be there."""
    spec = train_spec()
    entry = gaussians(spec, [0.35, 0.2, 0.05, 0.0], (0.02, 0.02, 0.005, 0.1))
    occupancy = OccupancyGrid(GRID, prior=0.3)
    dut = BeliefFusion([spec], GRID, dense_objects={"train": DensePoseOptions(yaw_bins=16)})
    unseen, _, _ = evaluate(dut, message([spec], [entry]), occupancy)
    np.testing.assert_allclose(unseen.type_probabilities[0], [0.5, 0.5], rtol=1e-9)
    probabilities = np.full(GRID.shape, 0.3)
    observed = np.zeros(GRID.shape, dtype=bool)
    observed[:14] = True  # x < 0.28 m: where the second car (centre x - 0.12) would be; seen almost free
    probabilities[observed] = 0.02
    occupancy.set_probabilities(probabilities, observed=observed)
    objects, cells, _ = evaluate(dut, message([spec], [entry]), occupancy)
    one, two = objects.type_probabilities[0]
    assert objects.consistent and two < 0.01 < 0.99 < one
    # The one-car type's mean keeps to the seen-free boundary's far side.
    assert objects.type_mean_poses[0][0][0] > 0.33
    assert float(cells.object_type_cells[0][1].sum()) < 0.01 * float(cells.object_type_cells[0][0].sum())


def test_bad_options_raise_named_errors():
    spec = train_spec()
    with pytest.raises(InvalidParameterError, match="'engine'"):
        BeliefFusion([spec], GRID, dense_objects={"engine": DensePoseOptions()})
    for bins in (0, -3, 2.5, True, "16"):
        with pytest.raises(InvalidParameterError, match="yaw_bins"):
            DensePoseOptions(yaw_bins=bins)
    for cutoff in (0.0, -1.0, float("inf"), float("nan"), "5", True):
        with pytest.raises(InvalidParameterError, match="support_stddevs"):
            DensePoseOptions(support_stddevs=cutoff)
    with pytest.raises(TypeError, match=r"dense_objects\['train'\]"):
        BeliefFusion([spec], GRID, dense_objects={"train": 16})
    with pytest.raises(InvalidParameterError, match="dense_objects"):
        BeliefFusion([spec], GRID, dense_objects=["train"])
    with pytest.raises(InvalidGeometryError, match="'train'.*'two cars'"):
        BeliefFusion([spec], VoxelGrid((8, 8, 5), 0.02), dense_objects={"train": DensePoseOptions(4)})
    assert BeliefFusion([spec], GRID, dense_objects={"train": DensePoseOptions(4)}).dense_objects == ("train",)
