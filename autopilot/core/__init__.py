"""The pure core: no sockets, clocks, event loop or MAVLink, time always an argument.

Two halves, one over the other:

* :mod:`autopilot.core.control` computes thrust: the model (4)–(9), the constrained MPC
  (12)–(18) with its QP backends, the observer (19), the drag-aware formulation beyond the
  paper, the limits (17)–(18) for commands the MPC did not plan, and eq. (3).
* :mod:`autopilot.core.vehicle` decides what the vehicle does: the control sample every loop
  runs, flight modes and the operator's requests, missions and their sequencer, failsafes, the
  surface reference, the parameter table, and the assembly of a vehicle from its config.

The vehicle's logic uses the control half; the control half never uses it (import-linter keeps
it so).
"""
