# The envelope MPC and the old software's hand-over across the speed range, with the vertical
# plane's coefficients of the simulated vehicle off what the controllers believe. Run it with
#
#   autopilot-sitl sweep configs/campaigns/envelope.yaml
#
# Each run: hover at 1 m until 20 s in the band, accelerate to the run's speed at 1 m, step to
# 2 m and back to 1 m at that speed, stop and hover at 1 m. The propeller holds at most
# 1.05 m/s (SP 22), so a demand of 1.2 m/s is flown at the propeller's top set-point
# (docs/campaigns.md). One factor at a time at x0.7 and x1.3, all together low and high, and
# the nominal model.
kind: flight
config: ../delphin2.yaml
depth_noise_m: 0.01           # the goals' 1 cm
max_duration_s: 600.0
legs:
  - {depth_m: 1.0, hold_s: 20.0, settle: true}
  - {depth_m: 1.0, hold_s: 60.0, cruise: true}
  - {depth_m: 2.0, hold_s: 60.0, cruise: true}
  - {depth_m: 1.0, hold_s: 60.0, cruise: true}
  - {depth_m: 1.0, hold_s: 40.0}
speeds_m_s: [0.0, 0.3, 0.6, 0.9, 1.2]
mismatch:
  nominal: {}
  sternplane_lift_low: {sternplane_lift: 0.7}
  sternplane_lift_high: {sternplane_lift: 1.3}
  sternplane_moment_low: {sternplane_moment: 0.7}
  sternplane_moment_high: {sternplane_moment: 1.3}
  hull_lift_low: {hull_lift: 0.7}
  hull_lift_high: {hull_lift: 1.3}
  hull_moment_low: {hull_moment: 0.7}
  hull_moment_high: {hull_moment: 1.3}
  surge_drag_low: {surge_drag: 0.7}
  surge_drag_high: {surge_drag: 1.3}
  thruster_loss_low: {thruster_loss: 0.7}
  thruster_loss_high: {thruster_loss: 1.3}
  all_low: {sternplane_lift: 0.7, sternplane_moment: 0.7, hull_lift: 0.7, hull_moment: 0.7, surge_drag: 0.7, thruster_loss: 0.7}
  all_high: {sternplane_lift: 1.3, sternplane_moment: 1.3, hull_lift: 1.3, hull_moment: 1.3, surge_drag: 1.3, thruster_loss: 1.3}
controllers: [envelope, handover]
seeds: [1, 2, 3]
