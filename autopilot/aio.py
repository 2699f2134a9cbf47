"""asyncio helpers shared by the service and the SITL: one task group owns every task."""

from __future__ import annotations

import asyncio
from collections.abc import Coroutine
from typing import Any


class StopRequestedError(Exception):
    """Raised inside the task group to end it on a clean shutdown."""


async def serve_until(stop: asyncio.Event, *jobs: Coroutine[Any, Any, None]) -> None:
    """Run ``jobs`` in one task group until ``stop`` is set; a failing job ends them all."""
    try:
        async with asyncio.TaskGroup() as group:
            for job in jobs:
                group.create_task(job)
            await stop.wait()
            raise StopRequestedError
    except* StopRequestedError:
        pass
