"""The MAVLink edge: links, telemetry logs and the protocol servers (missions, parameters)."""
