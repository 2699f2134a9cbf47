# The dive faults: dive to 3 m and hold it within +-0.2 m for 240 s; the campaigns start their
# faults at 60 s, with the vehicle settled at 3 m.
setpoints:
  - {depth_m: 3.0, hold_s: 240.0, band_m: 0.2}
