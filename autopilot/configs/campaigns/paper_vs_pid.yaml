# The paper's three tunings (Table 2), the best tuning a random search finds, the PID baseline
# the Delphin2 flew before MPC (tuned by a grid), and the drag-aware MPC beyond the paper
# (docs/model.md, (B1)-(B9)), all on the paper's tank test (section 4: 1 m, 3 m, 2 m, each
# held within +-0.2 m for 60 s) with and without a buoyancy step during the first hold; the
# drag-aware MPC also against vehicles that differ from what it believes, and noisier sensors.
# Run it with
#
#   autopilot-sitl sweep configs/campaigns/paper_vs_pid.yaml
#
# Searches fly two noise seeds; every comparison row is flown again on seeds 1-5. See
# docs/campaigns.md for what each key means and how the summary ranks; disturbance.yaml has the
# harder steps (-2 N, -10 N).
config: ../delphin2.yaml
max_duration_s: 600.0          # the tank test takes 230-300 s when it goes well
solver_time_limit_s: 1.0       # not the vehicle's 0.02 s: a run must not depend on the load

scenarios:
  tank:                        # the paper's test, B - W = 4 N throughout
    mission: ../missions/tank_test.yaml
  tank_lighter:                # 10 N lighter at 50 s, in the 1 m hold: B - W = 14 N, inside
    mission: ../missions/tank_test.yaml           # the 1.49-18.9 N a hover can hold
    buoyancy_steps: [{time_s: 50.0, change_n: 10.0}]
  tank_heavier:                # 1 N heavier at 50 s: B - W = 3 N, hover at 1.41/1.59 N
    mission: ../missions/tank_test.yaml
    buoyancy_steps: [{time_s: 50.0, change_n: -1.0}]
  # The vehicle is not what the controller believes (drag +-30 %, mass +-10 %).
  # The two corners a search is judged on: braking weakest, and drag strongest with the mass.
  heavy_low_drag:
    mission: ../missions/tank_test.yaml
    vehicle: {mass_scale: 1.1, drag_scale: 0.7}
  heavy_high_drag:
    mission: ../missions/tank_test.yaml
    vehicle: {mass_scale: 1.1, drag_scale: 1.3}

studies:
  - name: paper                # Table 2 as printed (r_w = 8 for the conservative set)
    controller: mpc
    tunings: [aggressive, balanced, conservative]
    scenarios: [tank, tank_lighter, tank_heavier]
    grid: {seed: [1, 2, 3, 4, 5]}

  - name: search               # the paper's open question: "further work on tuning"
    controller: mpc
    tunings: [balanced]        # the base; every sampled knob replaces its value
    scenarios: [tank, tank_lighter, tank_heavier]
    grid: {seed: [1, 2]}
    random:
      count: 48
      seed: 2013               # the year of the paper; the same seed gives the same points
      ranges:
        np: {low: 20, high: 150}
        nc: {low: 2, high: 16}
        r_w: {low: 0.05, high: 20.0, log: true}
        r_o: {low: 2.0, high: 200.0, log: true}
        w_pitch: {low: 0.2, high: 5.0, log: true}

  - name: pid                  # the baseline, tuned by this grid on the same scenarios
    controller: pid
    scenarios: [tank, tank_lighter, tank_heavier]
    grid:
      kp_depth: [5.0, 10.0, 20.0, 40.0, 80.0]      # N/m
      ki_depth: [0.0, 1.0, 3.0]                    # N/(m s)
      kd_depth: [50.0, 100.0, 200.0]               # N s/m
      zone_depth_m: [0.3, 1.0]                     # integrate only this close to the set-point
      d_filter_s: [1.0]            # a first sweep had 0.5 s too: more rate limiting, no faster
      kp_pitch: [60.0]             # N m/rad: about 1 rad/s with the z_g W restoring moment
      ki_pitch: [5.0]
      kd_pitch: [60.0]
      zone_pitch_rad: [0.05]
      seed: [1, 2]

  # The two PID rows of the grid (the same gains the report picks from study pid), on five seeds.
  - name: pid_fastest
    controller: pid
    scenarios: [tank, tank_lighter, tank_heavier]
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
      seed: [1, 2, 3, 4, 5]
  - name: pid_within_limits
    controller: pid
    scenarios: [tank, tank_lighter, tank_heavier]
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
      seed: [1, 2, 3, 4, 5]

  - name: drag_aware_search    # beyond the paper: a random search of the drag-aware settings,
    controller: mpc            # judged on the nominal tank test, the 10 N loss and both corners
    tunings: [drag_aware]
    scenarios: [tank, tank_lighter, heavy_low_drag, heavy_high_drag]
    grid: {seed: [1, 2]}
    random:
      count: 20
      seed: 12
      ranges:
        r_w: {low: 0.05, high: 0.2, log: true}
        nc: {low: 9, high: 14}
        da_force_noise_n: {low: 0.3, high: 0.6}
        da_mass_uncertainty: {low: 0.06, high: 0.18}
        da_drag_uncertainty: {low: 0.15, high: 0.45}
        da_overshoot_margin_m: {low: 0.0, high: 0.04}

  - name: drag_aware           # the shipped tuning (configs/delphin2.yaml), five seeds
    controller: mpc
    tunings: [drag_aware]
    scenarios: [tank, tank_lighter, tank_heavier]
    grid: {seed: [1, 2, 3, 4, 5]}

  - name: drag_aware_mismatch  # the controller's drag +-30 % and mass +-10 % off the vehicle
    controller: mpc
    tunings: [drag_aware]
    scenarios: [tank]
    grid:
      drag_scale: [0.7, 1.0, 1.3]
      mass_scale: [0.9, 1.0, 1.1]
      seed: [1, 2, 3, 4, 5]
  - name: drag_aware_inertia_zg   # pitch: inertia and CG height off what it believes
    controller: mpc
    tunings: [drag_aware]
    scenarios: [tank]
    grid: {inertia_scale: [0.8, 1.25], seed: [1, 2, 3, 4, 5]}
  - name: drag_aware_z_g
    controller: mpc
    tunings: [drag_aware]
    scenarios: [tank]
    grid: {z_g_m: [0.02, 0.045], seed: [1, 2, 3, 4, 5]}
  - name: drag_aware_noise     # sensor noise x0.5 to x3 (depth, pitch, pitch rate)
    controller: mpc
    tunings: [drag_aware]
    scenarios: [tank]
    grid: {noise_scale: [0.5, 2.0, 3.0], seed: [1, 2, 3, 4, 5]}

  # The same mismatch grid for the paper's fastest set and the fastest PID, for comparison.
  - name: aggressive_mismatch
    controller: mpc
    tunings: [aggressive]
    scenarios: [tank]
    grid:
      drag_scale: [0.7, 1.0, 1.3]
      mass_scale: [0.9, 1.0, 1.1]
      seed: [1, 2, 3, 4, 5]
  - name: pid_fastest_mismatch
    controller: pid
    scenarios: [tank]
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
      drag_scale: [0.7, 1.0, 1.3]
      mass_scale: [0.9, 1.0, 1.1]
      seed: [1, 2, 3, 4, 5]

  # What each part of the drag-aware MPC buys: each switched off in turn (docs/model.md).
  - name: ablation_no_learning     # the filter estimates a force only, no mass or drag error
    controller: mpc
    tunings: [drag_aware]
    scenarios: [tank, heavy_low_drag, heavy_high_drag]
    grid: {da_mass_uncertainty: [0.0], da_drag_uncertainty: [0.0], seed: [1, 2, 3, 4, 5]}
  - name: ablation_no_guard        # no overshoot guard (a 10 m margin never binds)
    controller: mpc
    tunings: [drag_aware]
    scenarios: [tank, heavy_low_drag, heavy_high_drag]
    grid: {da_overshoot_margin_m: [10.0], seed: [1, 2, 3, 4, 5]}
  - name: ablation_two_passes      # roll out and solve again when the plan moved by > 2 N
    controller: mpc
    tunings: [drag_aware]
    scenarios: [tank, heavy_low_drag, heavy_high_drag]
    grid: {da_iterations: [2], seed: [1, 2, 3, 4, 5]}

report:
  # All three nominal scenarios count: overshoot and settling are ranked on the undisturbed
  # test, disturbance peak and recovery on the two disturbed ones, everything else (hold
  # error, thrust, limits) on all three, each at its worst. Rows judged on other scenarios say so.
  scenarios: [tank, tank_lighter, tank_heavier]
  # Runs that end on a failsafe still count, as incomplete: the paper's aggressive and balanced
  # sets overshoot 0.5 m into the 1 N heavier vehicle's 3 m hold, sit on the thrust floor
  # for 10 s without closing in, and the DISTURBANCE failsafe surfaces them (the PID too, on
  # three of five seeds). The table shows them with their completion instead of leaving them out.
  require_complete: false
  traces: [tank, tank_lighter]
  trace_rows: [aggressive, "PID fastest, 5 seeds", drag-aware]   # the README's figure
  compare:
    - {label: aggressive, study: paper, setting: aggressive}
    - {label: balanced, study: paper, setting: balanced}
    - {label: conservative, study: paper, setting: conservative}
    # Fastest settling with no more overshoot than the paper's least-overshooting set (the
    # conservative one: 0.315 m here, rounded up) and holds within 5 cm in every scenario.
    # No setting of the search gets the tank test's overshoot under 0.23 m.
    - label: best MPC found
      study: search
      subject_to: {overshoot_max_m: 0.32, ss_error_max_m: 0.05}
    - label: best MPC, smooth  # the same, with thrust moves no rougher than the aggressive set's
      study: search
      subject_to: {overshoot_max_m: 0.32, ss_error_max_m: 0.05, rms_du_n: 0.25}
    # The PID rows: chosen by the grid (study pid, two seeds), shown on five seeds.
    - label: PID fastest       # the bounds of "best MPC found"; limits applied after the fact
      study: pid
      subject_to: {overshoot_max_m: 0.32, ss_error_max_m: 0.05}
    - label: PID within limits # tuned on the paper's test never to ask beyond 10 N, nor beyond
      study: pid               # 2 N/sample on more than 1 % of samples (the slew up from rest)
      subject_to: {clip_max_share: 0.0, rate_share: 0.01}
      judged_on: [tank]
    - {label: "PID fastest, 5 seeds", study: pid_fastest}
    - {label: "PID within limits, 5 seeds", study: pid_within_limits}
    # Beyond the paper. The search's pick: fastest settling within the drag-aware goals (docs/campaigns.md), judged on
    # the nominal test and both mismatch corners at their worst, with some margin for five
    # seeds (overshoot 0.14 m for the goal's 0.15 at the corners, recovery 6.5 s for its 7 s);
    # it is the shipped drag_aware tuning (configs/delphin2.yaml, rounded to 3 digits).
    - label: drag-aware, search
      study: drag_aware_search
      subject_to: {overshoot_max_m: 0.14, ss_error_max_m: 0.002, rms_du_n: 0.3,
                   dist_recovery_max_s: 6.5, violations: 0.0}
      judged_on: [tank, tank_lighter, heavy_low_drag, heavy_high_drag]
    - {label: drag-aware, study: drag_aware}
    - {label: "drag-aware, no learning", study: ablation_no_learning, judged_on: [tank]}
    - {label: "drag-aware, no guard", study: ablation_no_guard, judged_on: [tank]}
    - {label: "drag-aware, two passes", study: ablation_two_passes, judged_on: [tank]}
    # The mismatch grid: each row's worst case over drag x0.7-1.3 and mass x0.9-1.1.
    - {label: "drag-aware, mismatch", study: drag_aware_mismatch}
    - {label: "aggressive, mismatch", study: aggressive_mismatch}
    - {label: "PID fastest, mismatch", study: pid_fastest_mismatch}
    - {label: "drag-aware, inertia", study: drag_aware_inertia_zg}
    - {label: "drag-aware, z_g", study: drag_aware_z_g}
    - {label: "drag-aware, noise", study: drag_aware_noise}
