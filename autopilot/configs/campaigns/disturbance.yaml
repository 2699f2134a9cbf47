# Buoyancy steps during a hold (ArduSub's own tests use +-10 N), flown by the paper's three
# tunings with and without the disturbance feedforward of autopilot/core/control/disturbance.py, and
# by the two PID settings that paper_vs_pid.yaml selects. Run it with
#
#   autopilot-sitl sweep configs/campaigns/disturbance.yaml
#
# What can be held at all: hovering at zero pitch needs T_f + T_r = B - W with
# 0.55 T_f = 0.49 T_r, so 0.7 N <= T_f and T_r <= 10 N allow 1.49 N <= B - W <= 18.9 N.
# From B - W = 4 N a step of +10 N (lighter) lands at 14 N and can be held; -2 N lands at 2 N,
# just above the floor; -10 N (heavier) lands at -6 N: with both thrusters on their 0.7 N
# floor the vehicle still sinks, and no controller within the paper's limits can hold it.
config: ../delphin2.yaml
max_duration_s: 450.0
solver_time_limit_s: 1.0      # not the vehicle's 0.02 s: a run must not depend on the load (docs/campaigns.md)

scenarios:
  hold:
    mission: missions/hold_2m.yaml
  lighter_5n:
    mission: missions/hold_2m.yaml
    buoyancy_steps: [{time_s: 120.0, change_n: 5.0}]
  lighter_10n:
    mission: missions/hold_2m.yaml
    buoyancy_steps: [{time_s: 120.0, change_n: 10.0}]
  heavier_2n:
    mission: missions/hold_2m.yaml
    buoyancy_steps: [{time_s: 120.0, change_n: -2.0}]
  heavier_10n:                 # cannot be held within the paper's limits (see above)
    mission: missions/hold_2m.yaml
    buoyancy_steps: [{time_s: 120.0, change_n: -10.0}]

studies:
  - name: mpc
    controller: mpc
    tunings: [aggressive, balanced, conservative]
    scenarios: [hold, lighter_5n, lighter_10n, heavier_2n, heavier_10n]
    grid:
      dob_force_noise_n: [0.0, 0.05, 0.1, 0.2]   # 0: the paper's design, the option off
      seed: [1, 2]

  # The two PID settings paper_vs_pid.yaml selects, as single points.
  - name: pid_fastest
    controller: pid
    scenarios: [hold, lighter_5n, lighter_10n, heavier_2n, heavier_10n]
    grid:
      kp_depth: [40.0]
      ki_depth: [3.0]
      kd_depth: [100.0]
      zone_depth_m: [0.3]
      d_filter_s: [1.0]
      kp_pitch: [60.0]
      ki_pitch: [5.0]
      kd_pitch: [60.0]
      zone_pitch_rad: [0.05]
      seed: [1, 2]
  - name: pid_within_limits
    controller: pid
    scenarios: [hold, lighter_5n, lighter_10n, heavier_2n, heavier_10n]
    grid:
      kp_depth: [5.0]
      ki_depth: [1.0]
      kd_depth: [50.0]
      zone_depth_m: [0.3]
      d_filter_s: [1.0]
      kp_pitch: [60.0]
      ki_pitch: [5.0]
      kd_pitch: [60.0]
      zone_pitch_rad: [0.05]
      seed: [1, 2]

report:
  scenarios: [hold, lighter_5n, lighter_10n, heavier_2n]   # heavier_10n is shown, not ranked
  require_complete: false      # the conservative set does not complete heavier_2n
  traces: [lighter_10n, heavier_2n, heavier_10n]
  compare:
    - {label: aggressive, study: mpc, setting: aggressive dob_force_noise_n=0}
    - {label: aggressive + option, study: mpc, setting: aggressive dob_force_noise_n=0.1}
    - {label: conservative, study: mpc, setting: conservative dob_force_noise_n=0}
    - {label: conservative + option, study: mpc, setting: conservative dob_force_noise_n=0.1}
    - {label: PID fastest, study: pid_fastest}
    - {label: PID within limits, study: pid_within_limits}
  overlays:                    # the option's before and after, around the step at 120 s
    - name: lighter_10n
      scenario: lighter_10n
      pairs: [[aggressive, aggressive + option], [conservative, conservative + option]]
      start_s: 110.0
      end_s: 170.0
    - name: heavier_2n
      scenario: heavier_2n
      pairs: [[aggressive, aggressive + option], [conservative, conservative + option]]
      start_s: 110.0
      end_s: 300.0
