"""FFT and compiled kernels of dense pose beliefs (private to the package).

Arrays in, arrays out: the template spectra (kept per belief by
:class:`TemplateSpectra`), the convolution of a pose distribution with its
templates (the cells it covers), and the exact compiled anchor sums that
:meth:`drake_belief.DensePoseBelief.poses_meeting` uses.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import cast

import numpy as np
import scipy.fft

from drake_belief._jit import njit

# A belief keeps the FFTs of its distinct templates (for one FFT shape) while they take at most this many
# bytes (16 distinct 128^3 templates: 272 MB); larger sets are transformed anew on every fusion.
TEMPLATE_SPECTRA_CACHE_BYTES = 512 * 2**20


def fft_shape(shape: tuple[int, ...]) -> tuple[int, ...]:
    """The FFT shape of a grid of ``shape``: each axis rounded up to a size the FFT handles fast.

    The grid's own shape already avoids wrap-around (a valid anchor's cells
    never pass the grid's end); padding only rounds up.
    """
    return tuple(cast(int, scipy.fft.next_fast_len(int(n), real=True)) for n in shape)


def template_spectrum(template: np.ndarray, shape: tuple[int, ...], workers: int) -> np.ndarray:
    """rfftn of the template zero-padded to ``shape``, pruned: each pass transforms only non-zero lines."""
    spectrum = scipy.fft.rfft(template.astype(np.float64), n=shape[2], axis=2, workers=workers)
    spectrum = scipy.fft.fft(spectrum, n=shape[1], axis=1, workers=workers)
    return cast(np.ndarray, scipy.fft.fft(spectrum, n=shape[0], axis=0, workers=workers))


def unique_templates(templates: np.ndarray) -> list[list[int]]:
    """Bins grouped by identical template (a box at yaw and yaw + pi, say): each group needs one correlation."""
    groups: dict[bytes, list[int]] = {}
    for k in range(templates.shape[0]):
        groups.setdefault(templates[k].tobytes(), []).append(k)
    return list(groups.values())


class TemplateSpectra:
    """The FFTs of a template set's distinct templates, kept for one FFT shape.

    They are kept while they take at most :data:`TEMPLATE_SPECTRA_CACHE_BYTES`
    (read at each call); larger sets are transformed anew on every call.

    Args:
        templates: bool (K, tx, ty, tz), read-only (not copied).
    """

    __slots__ = ("_templates", "_groups", "_kept")

    def __init__(self, templates: np.ndarray):
        self._templates = templates
        self._groups: list[list[int]] | None = None
        self._kept: dict[tuple[int, ...], list[tuple[list[int], np.ndarray]]] = {}

    def for_shape(self, shape: tuple[int, ...], workers: int) -> Iterable[tuple[list[int], np.ndarray]]:
        """(bins, spectrum) for each distinct template: the bins that share it and its read-only rfftn at ``shape``."""
        if self._groups is None:
            self._groups = unique_templates(self._templates)
        groups = self._groups
        kept = self._kept.get(shape)
        if kept is not None:
            return kept
        spectrum_bytes = 16 * shape[0] * shape[1] * (shape[2] // 2 + 1)
        if len(groups) * spectrum_bytes > TEMPLATE_SPECTRA_CACHE_BYTES:
            return ((bins, template_spectrum(self._templates[bins[0]], shape, workers)) for bins in groups)
        spectra = []
        for bins in groups:
            spectrum = template_spectrum(self._templates[bins[0]], shape, workers)
            spectrum.setflags(write=False)
            spectra.append((bins, spectrum))
        self._kept.clear()
        self._kept[shape] = spectra
        return spectra


def convolve_templates(
    spectra: TemplateSpectra, probabilities: np.ndarray, workers: int, clip: bool = True
) -> np.ndarray:
    """sum_k (probabilities[k] convolved with template k), by FFT: an array of the grid's shape.

    With a pose distribution this is P(object covers cell j), clipped to
    [0, 1] (FFT rounding is ~1e-16); with ``clip=False`` the raw sums.

    Args:
        spectra: the templates' :class:`TemplateSpectra`.
        probabilities: (K, nx, ny, nz) float64 weights of the poses (k, a).
        workers: scipy.fft worker threads.
        clip: clip the result to [0, 1].
    """
    shape = probabilities.shape[1:]
    padded = fft_shape(shape)
    total = None
    for bins, spectrum_of_template in spectra.for_shape(padded, workers):
        # Bins with one template share one convolution: of the sum of their pose weights.
        poses = probabilities[bins[0]] if len(bins) == 1 else probabilities[bins].sum(axis=0)
        if not np.any(poses):
            continue
        spectrum = scipy.fft.rfftn(poses, s=padded, workers=workers)
        spectrum *= spectrum_of_template
        total = spectrum if total is None else np.add(total, spectrum, out=total)
    if total is None:
        return np.zeros(shape)
    values = cast(np.ndarray, scipy.fft.irfftn(total, s=padded, workers=workers, overwrite_x=True))
    values = values[: shape[0], : shape[1], : shape[2]]
    return np.clip(values, 0.0, 1.0) if clip else values


@njit
def anchor_sums_kernel(cells, values, offsets, out):  # pragma: no cover (compiled)
    """out[c - t] += values[c] for every cell c and template offset t with c - t inside the grid."""
    nx, ny, nz = out.shape
    for n in range(cells.shape[0]):
        for m in range(offsets.shape[0]):
            a0 = cells[n, 0] - offsets[m, 0]
            a1 = cells[n, 1] - offsets[m, 1]
            a2 = cells[n, 2] - offsets[m, 2]
            if 0 <= a0 < nx and 0 <= a1 < ny and 0 <= a2 < nz:
                out[a0, a1, a2] += values[n]
