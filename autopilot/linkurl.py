"""Link URLs as pymavlink and MAVProxy users write them: ``udpin:HOST:PORT``, ``serial:DEV:BAUD``…

Pure parsing, shared by the config loader (which rejects a bad URL before any link opens) and
the links themselves.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from autopilot.errors import LinkError

KINDS = ("udpin", "udpout", "tcp", "tcpin", "serial")
_URL = re.compile(r"^(udpin|udpout|tcp|tcpin):(\[[^\]]+\]|[^:]*):(\d{1,5})$")
_SERIAL = re.compile(r"^serial:(/[^:]+):(\d{1,7})$")
MAX_BAUD = 4_000_000


@dataclass(frozen=True)
class LinkUrl:
    """For ``serial``, ``host`` is the device path and ``port`` the baud rate."""

    kind: str
    host: str
    port: int

    def __str__(self) -> str:
        return f"{self.kind}:{self.host}:{self.port}"

    @property
    def device(self) -> str:
        return self.host

    @property
    def baud(self) -> int:
        return self.port


def parse_url(text: str) -> LinkUrl:
    """Parse a link URL or raise LinkError saying what is wrong with it."""
    serial = _SERIAL.match(text.strip())
    if serial is not None:
        baud = int(serial.group(2))
        if not 0 < baud <= MAX_BAUD:
            raise LinkError(f"bad link URL {text!r}: baud rate {baud} out of range")
        return LinkUrl("serial", serial.group(1), baud)
    match = _URL.match(text.strip())
    if match is None:
        raise LinkError(
            f"bad link URL {text!r}: expected udpin:HOST:PORT, udpout:HOST:PORT, "
            "tcp:HOST:PORT, tcpin:HOST:PORT or serial:/dev/DEVICE:BAUD"
        )
    kind, host, port_text = match.groups()
    port = int(port_text)
    host = host.strip("[]") or "0.0.0.0"
    if port > 65535 or (port == 0 and kind in ("udpout", "tcp")):
        raise LinkError(f"bad link URL {text!r}: port {port} out of range")
    return LinkUrl(kind, host, port)
