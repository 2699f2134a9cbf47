"""Beyond the paper: the drag-aware constrained MPC and its Kalman filter (docs/model.md, (B)).

Frame: z positive down, θ positive nose-up, thrust positive pushing the vehicle down; state
x = [z, w, θ, q] (m, m/s, rad, rad/s), inputs u = [T_vf, T_vr] (N), outputs y = [z, θ].

The paper's formulation (section 3) misjudges this vehicle's braking (its velocity-form model
folds the quadratic heave drag into a constant offset), freezes its plan after N_c samples, and
lets the depth noise drive plans onto the thrust floor, which biases the hold. This
one, derived in docs/model.md:

* (B1) thrust levels U_b held over blocks that grow geometrically from one sample and span N_p;
* (B2) a positional model of (1)–(2) at θ ≈ 0 with the buoyancy, the quadratic drag and force
  disturbances as a generalised force, the drag's slope at one speed inside A;
* (B3) the prediction, Y = Ψ U + free response, with the drag remainder known along it from
* (B4) a rollout of the heave velocity under the last plan's thrust
  (:class:`~.rollout.DragRollout`);
* (B5) cost (14) on the blocks' changes, (B6) limits (17)–(18) on every block, so on every
  sample, and (B6′) a guard: moving toward the set-point, the plan may not carry the vehicle
  more than a margin past it (a soft constraint with an exact penalty);
* (B7)–(B8) a Kalman filter of the heave with the force and the relative errors of mass and
  drag, and of the pitch with its moment (:class:`~.kalman.DragKalman`);
* (B9) per sample: correct with y(k), roll out, solve (DAQP), apply u(k) = U_0, predict.

Everything here is pure: time is the sample index, the caller owns the state. The modules:
:mod:`.model` (B2), :mod:`.blocks` (B1 and the rollout's windows), :mod:`.rollout` (B4),
:mod:`.problem` (B3–B6′) and :mod:`.kalman` (B7–B8).
"""
