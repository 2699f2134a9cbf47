"""The simulated Delphin2: nonlinear dynamics, thrusters, sensors and its MAVLink endpoint."""
