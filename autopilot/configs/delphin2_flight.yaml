# The Delphin2 configured to fly as well as hover: configs/delphin2.yaml with the envelope MPC's
# tuning active and forward speeds up to 1.0 m/s allowed (the transit mission,
# configs/missions/transit.yaml). Every other value is delphin2.yaml's, and a test holds the two
# files equal but for these two lines.
#
# Delphin2 hover-capable AUV: vehicle, thrusters, limits and MPC tunings.
#
# Source of every value: "Table 1" / "Table 2" / "text" / "eq. 3" refer to Steenson et al.,
# "Experimentally verified depth regulation for AUVs using constrained MPC" (../shared/seed).
# "assumed" marks values the paper does not give (see docs/model.md for the reasoning).
# Frame: z positive down, pitch positive nose-up, thrust positive pushing the vehicle down.

vehicle:
  rho_kg_m3: 1000.0          # Table 1, water density
  ref_area_m2: 0.08          # Table 1, printed "V (velocity) 0.08 m^2": the area V^(2/3)
  mass_heave_kg: 167.5       # Table 1, m_z
  inertia_pitch_kg_m2: 70.0  # Table 1, I_y
  weight_n: 540.0            # Table 1, W
  k_z: 0.0862                # Table 1, linear heave damping of the design model (4)
  k_q: 0.0131                # Table 1, linear pitch damping of the design model (4)
  x_front_m: 0.55            # Table 1, x_Tvf (forward of the CG)
  x_rear_m: -0.49            # Table 1, x_Tvr (aft of the CG)
  z_g_m: 0.03                # assumed: CG 3 cm below the centre of buoyancy
  buoyancy_surplus_n: 4.0    # assumed: B - W = 4 N, positively buoyant (the paper's ascents)
  c_dw: 5.0                  # assumed: heave drag coefficient against V^(2/3)
  c_dq: 2.0                  # assumed: pitch drag coefficient against V^(2/3)
  depth_rating_m: 50.0       # assumed: hull and pressure sensor rating; FS_MAX_DEPTH's bound
  max_speed_m_s: 1.0         # assumed: the transit's 1.0 m/s, within the propeller's 1.05 m/s at SP 22

thrusters:
  k_t: 0.46                  # assumed: with D below, eq. 3 gives 10 N = 1805 rpm, 0.7 N = 478 rpm
  diameter_m: 0.07           # assumed
  max_rpm: 2500.0            # assumed: the rpm a normalised actuator command of 1.0 stands for

limits:                      # [front, rear]
  u_min_n: [0.7, 0.7]        # text section 2: 0.7 N, about 500 rpm, above the motor dead band
  u_max_n: [10.0, 10.0]      # text section 2: 10 N, about 1800 rpm
  du_min_n: [-2.0, -2.0]     # text section 2: +-2 N per sample
  du_max_n: [2.0, 2.0]

controller:
  sample_time_s: 0.1         # text section 2: zero-order hold at 0.1 s
  tuning: envelope           # the tuning active at start
  q_ob: 1.0                  # Q_ob = I (section 3)
  tunings:                   # Table 2; output_weights = its last column "1" (depth, pitch)
    aggressive:
      np: 60
      nc: 8
      r_w: 0.5
      r_o: 50.0              # text section 4: r_o = 50 in the tank tests
      output_weights: [1.0, 1.0]
    balanced:
      np: 80
      nc: 8
      r_w: 4.0
      r_o: 50.0
      output_weights: [1.0, 1.0]
    conservative:
      np: 100
      nc: 8
      r_w: 8.0               # Table 2 (the caption of Fig. 6 says 12.0; Table 2 is used)
      r_o: 50.0
      output_weights: [1.0, 1.0]
    drag_aware:              # beyond the paper: docs/model.md (B1)-(B9)
      formulation: drag_aware
      np: 140                # 14 s: sees the whole braking of a 2 m descent
      nc: 13                 # move blocks spanning Np, from 1 sample, growing geometrically
      r_w: 0.131             # weight on each block's change of thrust
      r_o: 50.0              # not used: this formulation's observer is its Kalman filter
      output_weights: [1.0, 0.6]
      drag_aware:            # chosen by a search (docs/campaigns.md, "Results")
        depth_noise_m: 0.01      # the depth sensor's noise (assumed, as the simulator's)
        pitch_noise_rad: 0.003   # the pitch sensor's noise (assumed, as the simulator's)
        force_noise_n: 0.438     # heave disturbance random walk per sample
        moment_noise_n_m: 0.05   # pitch disturbance random walk per sample
        mass_uncertainty: 0.155  # the filter learns m_z and C_Dw errors of about this spread
        drag_uncertainty: 0.408
        overshoot_margin_m: 0.021  # moving toward the set-point, plan no more past it
        drag_slope_speed_m_s: 0.1  # the drag's slope at this speed is in the QP's model
        iterations: 1            # one rollout and solve per sample (2 flew no better)
    envelope:                # beyond the paper: hover to flight, the envelope MPC (docs/model.md,
      formulation: envelope  # "From hover to flight"); its other settings: controller.envelope below
      np: 90                 # assumed: 9 s, the braking of a 1 m dive from the surface in view
      nc: 8                  # assumed: as Table 2
      r_w: 0.5               # assumed: as the aggressive tuning, per N of thrust
      r_o: 50.0              # assumed: as the tank tests' observer (text section 4)
      output_weights: [1.0, 60.0]  # assumed: pitch weighed up to keep it within +-5 degrees at speed
  envelope:                  # beyond the paper: hover to flight with the sternplanes (docs/model.md,
                             # "From hover to flight"); the envelope MPC's settings beyond its
                             # tuning's (tunings.envelope: Np, Nc, r_w, r_o and output weights)
    fin_move_weight: 1.0     # assumed: a degree of sternplane weighs as a newton of thrust
    fin_centre_weight: 0.01  # assumed: a light pull of the sternplanes to centre
    trim_kept_thrust_n: 4.0  # assumed: 2 N a thruster, above the 0.7 N floor, stays with the thrusters
    trim_weight: 1000.0      # assumed: trims of 0.5, 1.6 and 0.7 degrees at 0.2, 0.5 and 1.0 m/s
    climb_pitch_deg: 4.0     # assumed: climbing at speed, within the 5 degrees pitch goal with 1 to spare
    climb_error_m: 0.3       # assumed: the climb pitch eases off inside the last 0.3 m of a climb
    climb_speed_m_s: 0.3     # assumed: half the climb pitch at 0.3 m/s, none at rest
    speed_gain: 5.0          # assumed: propeller set-points per m/s of speed error
    speed_integral_gain: 0.5 # assumed: set-points per m/s per second
  solver:                    # the QP solver; see autopilot/core/control/mpc.py and qp_daqp.py
    backend: osqp            # the paper's formulation: osqp (ADMM) or daqp (exact active set, ~2x
                             # faster step, `make bench`); the drag_aware one always runs daqp
    eps_abs: 1.0e-6          # OSQP only: its default 1e-3 tolerances miss the 1e-3 N accuracy goal
    eps_rel: 1.0e-6          # OSQP only
    max_iter: 4000           # ADMM iterations (osqp) or active-set iterations (daqp)
    time_limit_s: 0.02       # a fifth of the sample: a slower solve is a failed solve

vertical_plane:              # the vehicle at speed (docs/model.md, "From hover to flight"); sources are
                             # files of the Delphin2's public software, DelphinROSv3 (src/...)
  length_m: 2.0              # L of the lift and moment coefficients (lowlevel_controllers/scripts/depth_pitch_controller_MPC.py)
  thruster_loss_speed_m_s: 1.0  # tunnel thrust falls as exp(-|u|) (depth_pitch_controller_MPC.py T_coeff; archive/simulation.py)
  surge:                     # (m - X_udot) du/dt = F_p + X_uu |u| u (depth_pitch_controller_MPC.py rigidbodyDynamics)
    mass_kg: 79.2            # m (depth_pitch_controller_MPC.py rigidbodyDynamics)
    added_mass_kg: 3.469     # -X_udot (depth_pitch_controller_MPC.py rigidbodyDynamics: -3.46873716858361)
    drag_kg_m: 29.98         # -X_uu (depth_pitch_controller_MPC.py rigidbodyDynamics: -29.9811131464837)
  propeller:                 # thrust from the set-point (depth_pitch_controller_MPC.py propeller_model, after Turnock 2010 eq. 16.19)
    kt0: 0.1001              # K_T0 (propeller_model)
    j_alpha: 0.6947          # a (propeller_model)
    j_beta: 1.6243           # b (propeller_model)
    wake_fraction: 0.36      # w_t (propeller_model)
    thrust_deduction: 0.5    # t (propeller_model)
    diameter_m: 0.305        # D (propeller_model)
    rps_per_setpoint: 0.5451 # n = 0.5451 SP - 2.384 rev/s (propeller_model)
    rps_offset: 2.384        # (propeller_model)
    dead_band_setpoint: 10.0 # below SP 10 the propeller gives nothing (propeller_model)
    max_setpoint: 22.0       # the controller clips SP to 22 (depth_pitch_controller_MPC.py)
    rate_setpoint_per_s: 5.0 # assumed: one set-point per 0.2 s, as the old MPC moved its propeller input by +-1 per 0.2 s sample (conMatricesnew1)
  sternplanes:               # lift -1/2 rho L^2 C_l delta u|u|, moment -1/2 rho L^3 C_m delta u|u| (archive/simulation.py)
    lift_per_deg: 1.574e-4   # C_l per degree (depth_pitch_controller_MPC.py CombineJ fCl)
    moment_per_deg: 7.563e-5 # C_m per degree (depth_pitch_controller_MPC.py fCm)
    min_deg: -29.0           # depth_pitch_controller_MPC.py conMatricesnew1 CSmin
    max_deg: 30.0            # conMatricesnew1 CSmax
    rate_deg_per_s: 20.0     # +-4 degrees per 0.2 s sample (conMatricesnew1 dCSmax)
  hull:                      # lift -1/2 rho L^2 C_l alpha u|u|, moment +1/2 rho L^3 C_m alpha u|u| (depth_pitch_controller_MPC.py HL, HM);
                             # assumed: alpha is the angle of attack, pitch + w/u (the source takes the pitch alone)
    lift_per_deg: 0.001512   # hCl per degree (depth_pitch_controller_MPC.py)
    moment_per_deg: 0.0001596  # hCm per degree (depth_pitch_controller_MPC.py)
    pitch_damping_n_m_s: 24.2  # M_q per m/s: CombineJ's HDp grows by 20 |u| times its value at rest,
                             # -0.01303 x 1/2 rho V^(2/3) with V = 0.08 m^3 (depth_pitch_controller_MPC.py)

simulator:                   # the SITL vehicle (sitl/); the paper gives none of these
  substeps: 10               # assumed: RK4 steps per 0.1 s sample (sensors.rate_hz)
  tank_depth_m: 4.0          # text section 4: the tank is 4 m deep (the simulator's floor only)
  initial_depth_m: 0.0       # assumed: floating at the surface
  initial_pitch_rad: 0.0     # assumed
  thruster:                  # assumed: a small brushless tunnel thruster and its ESC
    time_constant_s: 0.15    # assumed: first-order lag of the rpm loop
    slew_rpm_per_s: 4000.0   # assumed
    dead_band_rpm: 300.0     # assumed: below this the motor stalls (text: nonlinear below 500 rpm)
    command_timeout_s: 0.5   # assumed: the ESC stops without a command for this long
    max_reverse_rpm: 2500.0  # the Delphin2's thruster board takes set-points up to 2500 rpm either
                             # way (DelphinROSv3 thruster_arduino.py; it zeroes those under 145 rpm)
    torque_coefficient: 0.06 # assumed: K_Q about an eighth of K_T, as small propellers at bollard
    motor_efficiency: 0.6    # assumed: a small brushless motor and its ESC
  propeller:                 # the rear propeller's electrical load (vertical_plane.propeller; sitl/power.py)
    efficiency: 0.42         # assumed: ideal (actuator-disk) over electrical power, a figure of merit of 0.7
                             # (a small propeller's open-water efficiency against the ideal one) times the
                             # thrusters' motor_efficiency 0.6 for its motor and ESC
  sensors:
    rate_hz: 10.0            # text section 2: one sample per 0.1 s
    surface_pressure_hpa: 1013.25  # assumed: standard atmosphere
    gravity_m_s2: 9.80665    # standard gravity
    depth_noise_m: 0.01      # assumed: 1 cm pressure-sensor noise (the paper adds "realistic" noise)
    pitch_noise_rad: 0.003   # assumed: about 0.2 degrees
    pitch_rate_noise_rad_s: 0.002  # assumed
    rpm_noise: 5.0           # assumed
    voltage_noise_v: 0.02    # assumed
    current_noise_a: 0.01    # assumed
    temperature_noise_c: 0.05  # assumed
    seed: 1                  # any fixed seed makes runs reproduce
  battery:                   # assumed: a 24 V pack, 27 V full, spent at 20 V
    full_v: 27.0             # assumed: open-circuit voltage when full
    empty_v: 20.0            # the Delphin2's software starts no mission below 20 V at rest and aborts
                             # one below 19 V (DelphinROSv3 state_initialise.py, default_parameters.yaml)
    capacity_ah: 20.0        # assumed
    internal_resistance_ohm: 0.15  # assumed: sags 1.2 V at full speed on both thrusters
    initial_charge: 1.0      # assumed: charged before the dive
    hotel_load_w: 60.0       # assumed: computer, sensors and board
  hull:                      # assumed: one heat capacity inside the pressure vessel
    water_temperature_c: 15.0  # assumed: as the SCALED_PRESSURE2 temperature the board reports
    initial_temperature_c: 20.0  # assumed: sealed in a 20 C lab
    thermal_resistance_k_per_w: 0.3  # assumed: the hotel load alone settles 18 K above the water,
                             # below the Delphin2's 45 C abort (DelphinROSv3 default_parameters.yaml)
    heat_capacity_j_per_k: 5000.0  # assumed: battery, electronics and air; 25 min time constant
    esc_heat_fraction: 0.1   # assumed: the ESCs' losses, inside the hull
  drop_weight:               # assumed: released by the board on controls[7] (docs/board.md)
    mass_kg: 2.0             # assumed: 17.9 N in water, more than a 10 N loss of buoyancy
    density_kg_m3: 11340.0   # lead
    release_time_s: 1.0      # assumed: an electromagnet letting go
  faults:                    # the sizes of the --fault kinds (sitl/faults.py); all assumed
    leak_n_per_s: 0.5        # assumed: water adds 0.5 N of weight a second
    leak_max_n: 20.0         # assumed: 2 litres, a flooded compartment
    heavy_n: 10.0            # assumed: a flooded compartment, beyond the 0.7-10 N thrust range
    battery_sag_v_per_s: 0.5 # assumed: a failing cell
    battery_sag_max_v: 8.0   # assumed: a full pack ends at 19 V, the Delphin2's abort voltage
    overheat_w: 1500.0       # assumed: a cell venting inside the hull, 0.3 K/s
    glitch_m: 2.0            # assumed: 40 times what the vehicle can move in one sample
    glitch_period_s: 5.0     # assumed
    clock_jump_s: 10800.0    # assumed: 3 hours forward
    clock_spike_s: 3600.0    # assumed: one sample 1 hour ahead
    clock_back_s: 1.0        # assumed: 1 s back
    reboot_boot_s: 0.1       # assumed: the first sample after a reboot at 0.1 s
  buoyancy_steps: []         # none by default; scenarios add e.g. {time_s: 200, change_n: -10}

service:                     # the onboard daemon, `autopilot`
  system_id: 1               # MAVLink system id of the vehicle
  component_id: 1            # MAV_COMP_ID_AUTOPILOT1
  vehicle_link: udpout:127.0.0.1:14560   # the board; autopilot-sitl listens here by default
  gcs_links: [udpout:127.0.0.1:14550]    # where MAVProxy and QGroundControl listen
  surface_pressure_hpa: null # null: calibrate at the surface; kept across restarts (docs/safety.md)
  calibration_samples: 10    # one second of pressure samples
  atmospheric_hpa: [870.0, 1090.0]  # air pressure ever recorded at sea level; lower it for a
                             # lake at altitude (about -120 hPa per 1000 m)
  recalibrate_within_m: 0.1  # restarted more than 10 cm below the stored surface: keep it
  calibration_steady_m: 0.025  # at rest: the window's line moves under 2.5 cm (1 cm noise moves it 1 cm, 1 sd;
                             # rising at its terminal 0.07 m/s the vehicle moves it 6.6 cm)
  gravity_m_s2: 9.80665      # standard gravity, for depth from pressure
  attitude_hz: 10.0          # ATTITUDE to ground stations
  position_hz: 4.0           # GLOBAL_POSITION_INT and VFR_HUD to ground stations
  gcs_max_datagrams_per_s: 500.0   # per ground-station peer; a flood beyond is dropped
  gcs_max_bytes_per_s: 100000.0
  gcs_signing: unsigned      # or required: sign ground-station links with STATE_DIR/signing.key
  log_retention:             # run logs and tlogs in the log directory (15-24 MB per hour running)
    max_total_mb: 2000.0     # oldest starts removed first; > 80 h of logs; null: no limit
    max_age_days: 90.0       # a season of trials to copy them off; null: kept whatever their age
    min_free_mb: 500.0       # warn ground stations below this free on the log filesystem; 0: never
    check_interval_s: 60.0   # checked at start and this often; files grow <= 0.4 MB in between

failsafe:                    # each is also a MAVLink parameter (FS_*); see docs/safety.md
  sensor_timeout_s: 0.5      # depth or attitude older than this: safe command and surface
  gcs_action: surface        # ground station lost while armed: disabled, continue, hold, surface
  gcs_timeout_s: 5.0         # no ground-station heartbeat for this long (once one was seen)
  max_depth_m: 3.8           # text section 4: a 4 m tank; keep 0.2 m off the floor (<= depth_rating_m)
  solver_fallback_samples: 5 # fly the last good plan this many samples after a failed solve
  saturation_timeout_s: 10.0 # a thrust limit held this long while the error grows: report it
  stuck_timeout_s: 2.0       # a reading repeated exactly this long is a stuck sensor (0: off)
  glitch_m: 0.3              # assumed: a depth this far from the last in one sample is a glitch (3 m/s: no vehicle of this kind)
  glitch_max: 5              # assumed: this many glitches in a row are the sensor failsafe (half a second)
  # The board's health (docs/board.md; docs/safety.md lists each threshold's source)
  health_timeout_s: 3.0      # assumed: battery, leak and hull reports lost after three of the board's 1 s
  leak_action: surface       # ArduSub FS_LEAK_ENABLE 2: surface on a leak
  battery_low_v: 20.0        # Delphin2 software: no mission starts below 20 V of motor voltage
  battery_critical_v: 19.0   # Delphin2 software: a mission in progress aborts below 19 V
  battery_timer_s: 10.0      # ArduPilot BATT_LOW_TIMER default: below the level for 10 s
  battery_low_action: surface       # end the mission and surface
  battery_critical_action: ascent   # surface with the emergency ascent from its first step
  temperature_max_c: 45.0    # Delphin2 software: abort above 45 degC inside the pressure vessel (ArduSub: 62)
  temperature_action: surface
  thruster_action: surface   # a thruster that does not follow: surface on the other (the failed one stopped)
  thruster_rpm_min: 300.0    # assumed: judged while commanded above 300 rpm (the 0.7 N floor is 500 rpm)
  thruster_follow: 0.5       # assumed: below half the commanded speed, in its direction, it does not follow
  thruster_timeout_s: 2.0    # assumed: for 2 s (the SITL's ESCs follow a step within 0.5 s)
  thruster_check_required: false  # arming needs a passed pre-dive thruster check (MAV_CMD_DO_MOTOR_TEST)
  # The operating envelope
  pitch_max_deg: 45.0        # Delphin2 software: abort beyond |pitch| 45 deg
  roll_max_deg: 30.0         # Delphin2 software: abort beyond |roll| 20-30 deg
  vertical_rate_max_m_s: 1.0 # assumed: twice the fastest descent of the tank test (0: off)
  envelope_timeout_s: 1.0    # assumed: beyond a limit for 1 s, not one noisy sample
  dive_time_max_s: 600.0     # Delphin2 software: abort a mission after 5-10 min (0: off)
  item_timeout_s: 180.0      # assumed: a set-point not reached within 3 min of becoming current (0: off)
  estimator_error_m: 0.5     # assumed: the depth 0.5 m from the estimate's prediction ...
  estimator_timeout_s: 2.0   # ... for 2 s: the estimate no longer follows the vehicle
  log_action: surface        # never dive unlogged
  # The emergency ascent
  ascent_rate_m_s: 0.1       # LSTS DUNE: a vehicle rising slower than 0.1 m/s after an abort is not rising
  ascent_window_s: 10.0      # assumed: judged over 10 s (DUNE: 60 s; a leak gains weight as it waits)
  reverse_thrust_n: 10.0     # assumed: each thruster may push up as hard as it pushes down (1800 rpm by eq. (3))
  drop_weight: true          # release the drop-weight if reverse thrust does not bring it up
  surface_depth_m: 0.3       # assumed: shallower than this the vehicle is at the surface
  depth_margin_m: 0.7        # measured: offline, the paper tunings overshoot a dive from the surface to 3.0-3.3 m by 0.50-0.62 m (drag_aware 0.04 m)
