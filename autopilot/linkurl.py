"""Link URLs as pymavlink and MAVProxy users write them: ``udpin:HOST:PORT``, ``udpout:…``.

Pure parsing, shared by the config loader (which rejects a bad URL before any link opens) and
the links themselves.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from autopilot.errors import LinkError

KINDS = ("udpin", "udpout", "tcp", "tcpin")
_URL = re.compile(r"^(udpin|udpout|tcp|tcpin):(\[[^\]]+\]|[^:]*):(\d{1,5})$")


@dataclass(frozen=True)
class LinkUrl:
    kind: str
    host: str
    port: int

    def __str__(self) -> str:
        return f"{self.kind}:{self.host}:{self.port}"


def parse_url(text: str) -> LinkUrl:
    """Parse a link URL or raise LinkError saying what is wrong with it."""
    match = _URL.match(text.strip())
    if match is None:
        raise LinkError(
            f"bad link URL {text!r}: expected udpin:HOST:PORT, udpout:HOST:PORT, "
            "tcp:HOST:PORT or tcpin:HOST:PORT"
        )
    kind, host, port_text = match.groups()
    port = int(port_text)
    host = host.strip("[]") or "0.0.0.0"
    if port > 65535 or (port == 0 and kind in ("udpout", "tcp")):
        raise LinkError(f"bad link URL {text!r}: port {port} out of range")
    return LinkUrl(kind, host, port)
