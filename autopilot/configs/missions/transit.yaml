# The transit from hover to flight and back (docs/model.md, "From hover to flight"): hover at
# 1 m, accelerate to 1.0 m/s at 1 m, hold 2 m at speed, stop and hover at 1 m again. Each hold
# counts once the depth is within the band; the speed holds from its item on (docs/missions.md).
# Needs a vehicle that flies (vehicle.max_speed_m_s >= 1.0) and the envelope tuning.
setpoints:
  - {depth_m: 1.0, hold_s: 30.0, band_m: 0.2}
  - {depth_m: 1.0, hold_s: 60.0, band_m: 0.2, speed_m_s: 1.0}
  - {depth_m: 2.0, hold_s: 90.0, band_m: 0.2}
  - {depth_m: 1.0, hold_s: 120.0, band_m: 0.2, speed_m_s: 0.0}
