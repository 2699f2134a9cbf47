"""The onboard service (``autopilot``): the asyncio daemon that flies the vehicle over MAVLink."""
