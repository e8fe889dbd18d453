"""The per-object and per-group parts of a fused posterior: :class:`ObjectPosterior`, :class:`GroupDistribution`
and :class:`JointGroup` (:class:`~drake_belief.posterior.Posterior` holds them; import them from there)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drake_belief.belief import ObjectBelief
from drake_belief.errors import InvalidParameterError

__all__ = [
    "GroupDistribution",
    "JointGroup",
    "ObjectPosterior",
]


class ObjectPosterior:
    """The fused distribution of one object: P(x_i = h | z, w) over its hypotheses."""

    __slots__ = ("belief", "probabilities", "log_scores")

    def __init__(self, belief: ObjectBelief, probabilities: np.ndarray, log_scores: np.ndarray):
        self.belief = belief
        probabilities.setflags(write=False)
        log_scores.setflags(write=False)
        self.probabilities = probabilities
        self.log_scores = log_scores  # sum over the footprint of log(p_j / psi)

    @property
    def name(self) -> str | None:
        return self.belief.name

    @property
    def labels(self) -> tuple:
        return self.belief.labels

    @property
    def effective_sample_size(self) -> float:
        """Kish's effective sample size (sum w)^2 / sum w^2 of the posterior weights over every hypothesis.

        For pose samples drawn from a proposal these weights are the
        importance weights times the grid's likelihood, so a value far below
        the hypothesis count says the estimate rests on few samples
        (:mod:`drake_belief.sampling`). See :attr:`type_effective_sample_sizes` per type.
        """
        w = self.probabilities
        square = float(np.dot(w, w))
        return 0.0 if square <= 0.0 else float(w.sum()) ** 2 / square

    @property
    def type_effective_sample_sizes(self) -> np.ndarray:
        """(T,) Kish's effective sample size of each type's posterior weights (0 for a type without mass).

        A type's samples estimate that type's pose posterior; its ESS against
        its sample count is how representative they stay. Hypotheses without
        types count as type 0.
        """
        types = self.belief.types
        if types is None:
            types = np.zeros(self.probabilities.shape[0], dtype=np.int64)
        count = int(types.max()) + 1 if types.size else 1
        sums = np.bincount(types, weights=self.probabilities, minlength=count)
        squares = np.bincount(types, weights=self.probabilities**2, minlength=count)
        result = np.zeros(count)
        np.divide(sums**2, squares, out=result, where=squares > 0)
        return result

    def type_probabilities(self, num_types: int | None = None) -> np.ndarray:
        """(T,) P(type t | z, w): the posterior summed over each type's hypotheses (``belief.types``).

        Types do not hold equally many hypotheses (a resampled set merges its
        duplicates), so sum by type index, never by reshaping the hypotheses.
        Hypotheses without types count as type 0.

        Args:
            num_types: the length of the result (at least the largest type index + 1); default that.

        Raises:
            InvalidParameterError: ``num_types`` is not an integer above every hypothesis' type index.
        """
        types = self.belief.types
        if types is None:
            types = np.zeros(self.probabilities.shape[0], dtype=np.int64)
        needed = int(types.max()) + 1 if types.size else 1
        if num_types is None:
            num_types = needed
        elif isinstance(num_types, bool) or not isinstance(num_types, (int, np.integer)) or num_types < needed:
            raise InvalidParameterError(
                f"num_types must be an integer of at least {needed} (the hypotheses' types), got {num_types!r}"
            )
        return np.bincount(types, weights=self.probabilities, minlength=int(num_types))

    def __repr__(self) -> str:
        best = int(np.argmax(self.probabilities))
        return (
            f"ObjectPosterior(name={self.name!r}, hypotheses={self.probabilities.shape[0]}, "
            f"best={self.labels[best]!r} at {self.probabilities[best]:.3g})"
        )


@dataclass(frozen=True)
class GroupDistribution:
    """The fused joint distribution of one group of objects (:meth:`Posterior.group_distributions`).

    Hypotheses are numbered as in :meth:`Posterior.hypothesis_probabilities`
    (a dense object's poses as its support). Exactly one of ``joint``,
    ``samples`` or ``probabilities`` is set:

    Attributes:
        members: the object indices of the group, in the order of the axes below.
        joint: an exact group of two or more objects: the normalised joint, an
            array of the members' hypothesis counts (read-only).
        samples: a sampled group: (N, len(members)) hypothesis indices of the
            accepted joint samples, with ``weights`` (N,) summing to 1.
        weights: the samples' normalised importance weights (None unless sampled).
        probabilities: a group of one: its object's posterior over hypotheses.
    """

    members: tuple[int, ...]
    joint: np.ndarray | None = None
    samples: np.ndarray | None = None
    weights: np.ndarray | None = None
    probabilities: np.ndarray | None = None


class JointGroup:
    """One connected group of objects, fused jointly.

    Attributes:
        members: the object indices of the group.
        joint: the exact joint over the members (an array of their hypothesis
            counts), or None for a group of one or a sampled group. A pair's
            joint is built from its marginals' ingredients when first read.
        samples: (N, len(members)) joint samples of a sampled group, else None.
        sample_weights: (N,) normalised importance weights of those samples.
        num_proposed: how many joint states were proposed to get them.
    """

    def __init__(self, members: tuple[int, ...]):
        self.members = members
        self._joint: np.ndarray | None = None
        self._pair: tuple | None = None  # (p_a, p_b, overlaps, total): a pair's joint, unbuilt
        self.samples: np.ndarray | None = None
        self.sample_weights: np.ndarray | None = None
        self.num_proposed = 0

    @property
    def joint(self) -> np.ndarray | None:
        if self._joint is None and self._pair is not None:
            p_a, p_b, overlaps, total = self._pair
            joint = np.outer(p_a, p_b)
            joint[overlaps] = 0.0
            joint /= total
            joint.setflags(write=False)
            self._joint, self._pair = joint, None
        return self._joint

    @joint.setter
    def joint(self, value: np.ndarray | None) -> None:
        self._joint, self._pair = value, None

    def set_pair_joint(self, p_a: np.ndarray, p_b: np.ndarray, overlaps: np.ndarray, total: float) -> None:
        """Hold a pair's joint unbuilt: P_a(h_a) P_b(h_b) [no shared cell] / total, built when :attr:`joint` is read.

        Args:
            p_a: (H_a,) the first member's lone posterior.
            p_b: (H_b,) the second member's lone posterior.
            overlaps: bool (H_a, H_b): do the two hypotheses share a cell.
            total: the sum of the unnormalised joint.
        """
        self._joint, self._pair = None, (p_a, p_b, overlaps, total)

    def effective_sample_size(self) -> float:
        """Kish's effective sample size (sum w)^2 / sum w^2 over every proposed joint state.

        Rejected proposals have weight 0 and accepted ones equal weights, so
        this is the number of accepted samples.
        """
        if self.samples is None:
            raise InvalidParameterError(f"group {self.members} is not sampled")
        weights = self.sample_weights
        assert weights is not None  # set with the samples
        return float(weights.sum() ** 2 / np.dot(weights, weights))
