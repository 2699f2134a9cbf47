"""MAVLink FTP in the service: the sans-IO server (:mod:`autopilot.mavlink.ftp_server`) fed the
ground stations' FILE_TRANSFER_PROTOCOL messages, its replies sent back to the asker.

Its one file, ``@PARAM/param.pck``, is packed from the parameter server's values in force
whenever a session opens it, so a ground station that fetches the parameters over FTP first
(MAVProxy) gets them at once, equal to what PARAM_REQUEST_LIST answers.
"""

from __future__ import annotations

import time
from typing import ClassVar

from autopilot.mavlink import param_pck
from autopilot.mavlink.ftp_server import FtpServer
from autopilot.mavlink.links import Link
from autopilot.mavlink.param_server import ParamServer
from autopilot.mavlink.peers import Message, Peer
from autopilot.service.parts import Part, Reply


class FileTransfer(Part):
    """See the module docstring."""

    handles: ClassVar[frozenset[str]] = frozenset({"FILE_TRANSFER_PROTOCOL"})

    def __init__(self, params: ParamServer) -> None:
        self._server = FtpServer(lambda defaults: param_pck.pack(params.in_force(), defaults))

    def handle(self, link: Link, peer: Peer, msg: Message) -> list[Reply]:
        answers = self._server.handle(msg, (link.name, peer.address), time.monotonic())
        return [Reply(reply, (link, peer)) for reply, _ in answers]
