# The dive faults: each of the SITL's vehicle and sensor faults at 3 m, flown through the one
# control sample (failsafes, emergency ascent, drop-weight) on the nominal vehicle and on one
# that turns 10 N heavier at the fault's onset (B - W = -6 N: a flooded compartment besides).
# A run that latches a failsafe goes on until the vehicle is at the surface in truth. Run it with
#
#   autopilot-sitl sweep configs/campaigns/dive_faults.yaml
#
# and the summary's Faults section has a row per fault and vehicle: the failsafes, when the first
# latched after the onset, whether and when the vehicle was at the surface. The fault sizes are
# the config's simulator.faults (sitl/faults.py); "neutral" is heavy with B - W falling by 4 N
# (to 0), "glitch_run" a pressure sensor that glitches every sample. docs/safety.md's table of
# the same cases comes from `python -m autopilot_tools.faulttable`, which flies this file.
config: ../delphin2.yaml
max_duration_s: 400.0
solver_time_limit_s: 1.0      # not the vehicle's 0.02 s: a run must not depend on the load (docs/campaigns.md)

scenarios:
  leak:
    mission: missions/hold_3m.yaml
    faults: [leak@60]
  leak_heavy:
    mission: missions/hold_3m.yaml
    faults: [leak@60]
    buoyancy_steps: [{time_s: 60.0, change_n: -10.0}]
  battery_sag:
    mission: missions/hold_3m.yaml
    faults: [battery-sag@60]
  battery_sag_heavy:
    mission: missions/hold_3m.yaml
    faults: [battery-sag@60]
    buoyancy_steps: [{time_s: 60.0, change_n: -10.0}]
  heavy:
    mission: missions/hold_3m.yaml
    faults: [heavy@60]
  heavy_heavy:
    mission: missions/hold_3m.yaml
    faults: [heavy@60]
    buoyancy_steps: [{time_s: 60.0, change_n: -10.0}]
  neutral:
    mission: missions/hold_3m.yaml
    faults: [heavy@60]
    fault_sizes: {heavy_n: 4.0}
  neutral_heavy:
    mission: missions/hold_3m.yaml
    faults: [heavy@60]
    fault_sizes: {heavy_n: 4.0}
    buoyancy_steps: [{time_s: 60.0, change_n: -10.0}]
  thruster_stall_front:
    mission: missions/hold_3m.yaml
    faults: [thruster-stall-front@60]
  thruster_stall_front_heavy:
    mission: missions/hold_3m.yaml
    faults: [thruster-stall-front@60]
    buoyancy_steps: [{time_s: 60.0, change_n: -10.0}]
  thruster_reversed_rear:
    mission: missions/hold_3m.yaml
    faults: [thruster-reversed-rear@60]
  thruster_reversed_rear_heavy:
    mission: missions/hold_3m.yaml
    faults: [thruster-reversed-rear@60]
    buoyancy_steps: [{time_s: 60.0, change_n: -10.0}]
  temperature:
    mission: missions/hold_3m.yaml
    faults: [temperature@60]
  temperature_heavy:
    mission: missions/hold_3m.yaml
    faults: [temperature@60]
    buoyancy_steps: [{time_s: 60.0, change_n: -10.0}]
  glitch:
    mission: missions/hold_3m.yaml
    faults: [glitch@60]
  glitch_heavy:
    mission: missions/hold_3m.yaml
    faults: [glitch@60]
    buoyancy_steps: [{time_s: 60.0, change_n: -10.0}]
  glitch_run:
    mission: missions/hold_3m.yaml
    faults: [glitch@60]
    fault_sizes: {glitch_period_s: 0.1}
  glitch_run_heavy:
    mission: missions/hold_3m.yaml
    faults: [glitch@60]
    fault_sizes: {glitch_period_s: 0.1}
    buoyancy_steps: [{time_s: 60.0, change_n: -10.0}]

studies:
  - name: mpc
    controller: mpc
    tunings: [aggressive, drag_aware]
    scenarios:
      - leak
      - leak_heavy
      - battery_sag
      - battery_sag_heavy
      - heavy
      - heavy_heavy
      - neutral
      - neutral_heavy
      - thruster_stall_front
      - thruster_stall_front_heavy
      - thruster_reversed_rear
      - thruster_reversed_rear_heavy
      - temperature
      - temperature_heavy
      - glitch
      - glitch_heavy
      - glitch_run
      - glitch_run_heavy
    grid:
      seed: [1, 2]

report:
  scenarios: [leak, battery_sag, heavy, neutral, thruster_stall_front, thruster_reversed_rear, temperature, glitch, glitch_run]
  require_complete: false      # a fault's run ends at the surface, not with the mission
  compare:
    - {label: aggressive, study: mpc, setting: aggressive}
    - {label: drag-aware, study: mpc, setting: drag_aware}
