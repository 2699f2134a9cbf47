"""Beyond the paper, its own future work: one constrained MPC of depth and pitch from hover to
flight (docs/model.md, "From hover to flight").

Frame: z positive down, θ positive nose-up, u the surge speed (positive ahead), thrust positive
pushing the vehicle down, the sternplane angle δ in degrees, positive lifting the stern. State
x = [z, w, θ, q], inputs [T_vf, T_vr, δ] (N, N, degrees), outputs y = [z, θ].

* :mod:`.model`: the linear model (4) with the vertical plane's terms, linearised at the speed;
  at u = 0 it is (4) with a sternplane column of zeros;
* :mod:`.speed`: the surge speed, estimated from the propeller's set-point through the surge
  model (or measured, when the board has a log), and the speed loop that sets the propeller;
* :mod:`.problem`: the QP of (12)–(18) on that model, built each sample at the speed, with
  amplitude and rate limits on every move of every input;
* :mod:`.controller`: one sample: speed, model, observer (19), QP, eq. (16).

Pure: time is the sample index, the caller owns the state.
"""
