"""A bare board peer: what the autopilot's side of the board link sees, on a UDP socket."""

from __future__ import annotations

import socket

from autopilot.mavlink.dialect import delphin as mavlink2

RECV_TIMEOUT_S = 5.0
SAMPLE_MESSAGES = frozenset(
    {
        "ATTITUDE",
        "ESC_STATUS",
        "SCALED_PRESSURE",
        "BATTERY_STATUS",
        "SYS_STATUS",
        "SIM_STATE",
        "SCALED_PRESSURE2",
    }
)
"""What the SITL board sends in each sample's datagram (docs/board.md), SCALED_PRESSURE2 last."""


class Client:
    """A bare MAVLink 2 endpoint on a UDP socket: what a board's peer sees."""

    def __init__(self, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.settimeout(RECV_TIMEOUT_S)
        self.address = ("127.0.0.1", port)
        self.encoder = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
        self.decoder = mavlink2.MAVLink(None)

    def send(self, msg: mavlink2.MAVLink_message) -> None:
        self.sock.sendto(msg.pack(self.encoder), self.address)
        self.encoder.seq = (self.encoder.seq + 1) % 256

    def messages(self):  # type: ignore[no-untyped-def]
        while True:
            data, _ = self.sock.recvfrom(65536)
            yield from self.decoder.parse_buffer(data) or []

    def command(
        self, t_ms: int, front_rpm: float, rear_rpm: float, max_rpm: float, release: float = 0.0
    ) -> None:
        """SET_ACTUATOR_CONTROL_TARGET answering the sample at ``t_ms``; ``release``: the
        drop-weight's control (docs/board.md)."""
        controls = [front_rpm / max_rpm, rear_rpm / max_rpm, 0.0, 0.0, 0.0, 0.0, 0.0, release]
        self.send(
            mavlink2.MAVLink_set_actuator_control_target_message(t_ms * 1000, 0, 1, 158, controls)
        )

    def close(self) -> None:
        self.sock.close()


def samples(client: Client):  # type: ignore[no-untyped-def]
    """Yield (time_boot_ms, {type: message}) once per sensor sample (ending at SCALED_PRESSURE2)."""
    group: dict[str, mavlink2.MAVLink_message] = {}
    for msg in client.messages():
        kind = msg.get_type()
        if kind in SAMPLE_MESSAGES:
            group[kind] = msg
        if kind == "SCALED_PRESSURE2":
            yield msg.time_boot_ms, group
            group = {}
