"""Log-odds arithmetic of fusion (private to the package): log sigmoid and each cell's log(p_j / psi).

Explicit and dense fusion share these formulas, so that both give a cell the
same ratio to the last bit. The numba kernels of :mod:`drake_belief._fusion_kernels`
compile the same formula per cell.
"""

from __future__ import annotations

import numpy as np

from drake_belief.grid import OccupancyGrid


def log_sigmoid(log_odds: np.typing.ArrayLike) -> np.ndarray:
    """log(1 / (1 + exp(-l))), stable for large |l| and exact at +-inf."""
    values = np.asarray(log_odds, dtype=np.float64)
    # log(sigmoid(l)) = min(l, 0) - log1p(exp(-|l|)): one branch-free form, exact at +-inf.
    with np.errstate(over="ignore"):
        return np.minimum(values, 0.0) - np.log1p(np.exp(-np.abs(values)))


def swept_log_odds(occupancy: OccupancyGrid) -> float:
    """The log-odds at which a swept cell counts: logit of ``occupancy.swept_occupancy``."""
    return float(np.log(occupancy.swept_occupancy) - np.log1p(-occupancy.swept_occupancy))


def cell_log_ratios(occupancy: OccupancyGrid, flat_cells: np.ndarray | None = None) -> np.ndarray:
    """log(p_j / psi) of the given flat cells, or of every cell, with swept cells at ``swept_occupancy``.

    psi is the prior as the grid stores it (float32 log-odds), so an untouched
    cell gives exactly 0.

    Args:
        occupancy: the grid.
        flat_cells: flat cell indices; None for every cell.

    Returns:
        float64, one value per entry of ``flat_cells``, or an array of
        ``grid.shape`` without it.
    """
    occupancy = occupancy.copy()  # log-odds and swept of one state, whatever another thread does to the grid
    if flat_cells is None:
        log_odds = occupancy.log_odds.astype(np.float64)
        swept = occupancy.swept
    else:
        log_odds = occupancy.log_odds.reshape(-1)[flat_cells].astype(np.float64)
        swept = occupancy.swept.reshape(-1)[flat_cells]
    if np.any(swept):
        log_odds[swept] = swept_log_odds(occupancy)
    return log_sigmoid(log_odds) - float(log_sigmoid(np.float64(occupancy.prior_log_odds)))


__all__ = ["cell_log_ratios", "log_sigmoid", "swept_log_odds"]
