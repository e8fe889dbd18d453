"""Choosing what to do next by the belief: information gain per second over candidate actions.

:func:`choose_action` is the rule: given each candidate action's expected
information gain (bits, e.g. :func:`drake_belief.expected_information_gain`
over the cells the action would reveal or sweep) and its duration (seconds),
take the action with the most bits per second; with no positive rate, the
fallback (typically "look on"). :func:`key_coverage` is the per-key-value
coverage a scenario reads to find the cells where the question's answers
disagree (the library's :func:`~drake_belief.systems.sweep.class_coverage`,
indexed by the key's value).
"""

from __future__ import annotations

from collections.abc import Callable, Hashable, Mapping
from dataclasses import dataclass, field

import numpy as np

from drake_belief.errors import InvalidParameterError
from drake_belief.posterior import Posterior
from drake_belief.systems.sweep_candidates import class_coverage


@dataclass
class ActionChoice:
    """What :func:`choose_action` computed.

    Attributes:
        action: the chosen action's name.
        gains: per action, the expected information gain (bits).
        durations: per action, how long it takes (s).
        rates: per action, gain per second (bits/s).
        reason: one line: each action's gain, duration and rate, with its note.
    """

    action: str
    gains: dict[str, float]
    durations: dict[str, float]
    rates: dict[str, float]
    reason: str
    notes: dict[str, str] = field(default_factory=dict)

    def as_dict(self) -> dict:
        """The choice as plain data (for a JSON report)."""
        return {
            "action": self.action,
            "gains_bits": self.gains,
            "durations_s": self.durations,
            "bits_per_second": self.rates,
            "reason": self.reason,
        }


def choose_action(
    gains: Mapping[str, float],
    durations: Mapping[str, float],
    *,
    fallback: str | None = None,
    notes: Mapping[str, str] | None = None,
) -> ActionChoice:
    """The action with the most expected information gain per second.

    Ties go to the action that is not ``fallback``, then to the first one
    given; when no rate is positive the fallback is chosen.

    Args:
        gains: action name -> expected information gain (bits, >= 0).
        durations: action name -> duration (s, > 0); the same names as ``gains``.
        fallback: the action taken when nothing gains (one of the names; default:
            the first name given).
        notes: optional text per action for :attr:`ActionChoice.reason`.

    Returns:
        An :class:`ActionChoice`.

    Raises:
        InvalidParameterError: no actions, names that differ between ``gains`` and
            ``durations``, an unknown fallback, a negative or non-finite gain, or a
            duration that is not positive and finite.
    """
    names = list(gains)
    if not names:
        raise InvalidParameterError("choose_action needs at least one candidate action, got none")
    if set(names) != set(durations):
        raise InvalidParameterError(
            f"gains and durations must name the same actions, got {sorted(names)} and {sorted(durations)}"
        )
    fallback = names[0] if fallback is None else fallback
    if fallback not in gains:
        raise InvalidParameterError(f"fallback {fallback!r} is not one of the actions {names}")
    gain_values, duration_values = {}, {}
    for name in names:
        gain, duration = float(gains[name]), float(durations[name])
        if not (np.isfinite(gain) and gain >= 0.0):
            raise InvalidParameterError(f"the gain of {name!r} must be finite bits >= 0, got {gains[name]!r}")
        if not (np.isfinite(duration) and duration > 0.0):
            raise InvalidParameterError(f"the duration of {name!r} must be finite and > 0, got {durations[name]!r}")
        gain_values[name], duration_values[name] = gain, duration
    rates = {name: gain_values[name] / duration_values[name] for name in names}
    best = max(names, key=lambda name: (rates[name], name != fallback))
    if rates[best] <= 0:
        best = fallback
    notes = dict(notes or {})
    reason = ", ".join(
        f"{name}: {gain_values[name]:.3f} bit in {duration_values[name]:.1f} s = {rates[name]:.3f} bit/s"
        f"{notes.get(name, '')}"
        for name in names
    )
    return ActionChoice(best, gain_values, duration_values, rates, reason, notes)


def key_coverage(
    posterior: Posterior, object: int, key: Callable[[object], Hashable], values: list[Hashable]
) -> np.ndarray:
    """(len(values), num_cells): P(cell covered | key = value) for each of ``values``, in their order.

    The library's :func:`~drake_belief.systems.sweep.class_coverage`, indexed by
    the key's value instead of the order in which values first occur among the
    labels; a value no hypothesis has covers nothing (a row of zeros).
    """
    _, coverage = class_coverage(posterior, object, key)
    # class_coverage numbers the key's values in the order they first occur among the labels.
    order = list(dict.fromkeys(key(label) for label in posterior.objects[object].labels))
    result = np.zeros((len(values), posterior.grid.num_cells))
    for index, value in enumerate(order):
        if value in values:
            result[values.index(value)] = coverage[index]
    return result


__all__ = ["ActionChoice", "choose_action", "key_coverage"]
