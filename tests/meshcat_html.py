"""Reading a Meshcat static HTML page back (shared by the visualiser and example tests)."""

from __future__ import annotations

import base64
import re

# Meshcat's StaticHtml embeds each command as a base64 msgpack data URL.
_COMMAND = re.compile(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)")


def html_commands(html: str) -> list[bytes]:
    """The msgpack commands embedded in a Meshcat static HTML page."""
    return [base64.b64decode(match.group(1)) for match in _COMMAND.finditer(html)]
