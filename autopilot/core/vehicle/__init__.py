"""What the vehicle does (pure): the control sample, modes and requests, missions, failsafes,
the surface reference and the parameters, each a function of frozen state and the time."""
