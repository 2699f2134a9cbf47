"""MAVLink glue of the vehicle: pure message builders and sans-IO protocol state machines."""
