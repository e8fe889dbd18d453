"""Reading a Meshcat static HTML page back, and its screenshots (shared by the visualiser and example tests)."""

from __future__ import annotations

import base64
import re

import numpy as np
from PIL import Image

# Meshcat's StaticHtml embeds each command as a base64 msgpack data URL.
_COMMAND = re.compile(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)")


def html_commands(html: str) -> list[bytes]:
    """The msgpack commands embedded in a Meshcat static HTML page."""
    return [base64.b64decode(match.group(1)) for match in _COMMAND.finditer(html)]


def hue_fractions(path, colors: dict[str, tuple[float, float, float]]) -> dict[str, float]:
    """Fraction of a screenshot's pixels near each colour's hue (within 35 degrees, and saturated).

    Lighting makes a face darker or paler, and a translucent layer in front of
    it tints it, but leaves its hue near the colour's own: so the count holds
    for every face of a cell, seen through free space or not.
    """
    pixels = np.asarray(Image.open(path).convert("RGB"), dtype=np.float64) / 255.0

    def hue(rgb: np.ndarray) -> np.ndarray:
        top, bottom = rgb.max(axis=-1), rgb.min(axis=-1)
        chroma = np.where(top > bottom, top - bottom, 1.0)
        r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
        degrees = np.where(
            top == r, (g - b) / chroma % 6, np.where(top == g, (b - r) / chroma + 2, (r - g) / chroma + 4)
        )
        return 60.0 * degrees

    saturated = pixels.max(axis=-1) - pixels.min(axis=-1) > 0.15
    pixel_hue = hue(pixels)
    fractions = {}
    for name, color in colors.items():
        difference = np.abs((pixel_hue - hue(np.asarray(color)) + 180.0) % 360.0 - 180.0)
        fractions[name] = float((saturated & (difference < 35.0)).mean())
    return fractions
