"""The failsafes' thresholds: stale, stuck and glitching sensors, the ground station lost, the depth
limit, failed solves and saturation; the board's health (battery, leak, hull temperature,
thrusters); the operating envelope (attitude, vertical rate, dive and item time, the estimator);
and the emergency ascent. Every one is a MAVLink parameter; docs/safety.md lists them with their
sources."""

from __future__ import annotations

from dataclasses import dataclass, field

from autopilot.config.fields import (
    param,
)

GCS_ACTIONS = ("disabled", "continue", "hold", "surface")
"""What the ground-station-heartbeat failsafe does; the index is the FS_GCS_ACTION parameter."""
ACTIONS = ("disabled", "warn", "surface")
"""What a health failsafe does (ArduSub's FS_LEAK_ENABLE: 0 disabled, 1 warn only, 2 surface)."""
CRITICAL_ACTIONS = ("disabled", "warn", "surface", "ascent")
"""As :data:`ACTIONS`, and ``ascent``: surface with the emergency ascent from its first step."""


@dataclass(frozen=True)
class FailsafeParams:
    """Failsafe thresholds; each is also a MAVLink parameter (FS_*), so it can be tuned live."""

    sensor_timeout_s: float = field(
        metadata=param(
            "FS_SENS_TOUT",
            "stale sensor data after, s",
            advised=(
                0.25,
                2.0,
                "under 2.5 samples a late datagram trips it; over 2 s the "
                "vehicle flies blind that long",
            ),
            gt=0.0,
            le=10.0,
        )
    )
    """Depth or attitude older than this (board time) is stale: no MPC, safe command, surface."""
    gcs_action: str = field(
        metadata=param("FS_GCS_ACTION", "GCS lost: " + ", ".join(GCS_ACTIONS), choices=GCS_ACTIONS)
    )
    """On losing the ground station (once seen, while armed)."""
    gcs_timeout_s: float = field(
        metadata=param(
            "FS_GCS_TOUT",
            "GCS heartbeat lost after, s",
            advised=(3.0, 600.0, "under three 1 Hz heartbeats one lost datagram trips it"),
            gt=0.0,
            le=600.0,
        )
    )
    max_depth_m: float = field(metadata=param("FS_MAX_DEPTH", "surface when deeper, m", gt=0.0))
    """Deeper than this: surface. Missions deeper than this are refused. At most the vehicle's
    ``depth_rating_m`` (:meth:`autopilot.config.VehicleConfig.check_settings`)."""
    solver_fallback_samples: int = field(
        metadata=param(
            "FS_SOLVER_MAX", "samples on the last plan after failed solves", ge=0, le=100
        )
    )
    """Samples flown on the last good plan after failed solves, before the safe command."""
    saturation_timeout_s: float = field(
        metadata=param(
            "FS_SAT_TOUT",
            "saturated and losing ground for, s",
            advised=(3.0, 600.0, "a set-point step saturates the thrust for seconds"),
            gt=0.0,
            le=600.0,
        )
    )
    """A thrust limit held this long while the depth error grows: a disturbance it cannot hold."""
    stuck_timeout_s: float = field(
        metadata=param("FS_STUCK_TOUT", "frozen sensor reading for, s (0: off)", ge=0.0, le=60.0)
    )
    """A pressure or attitude reading repeated exactly this long is a stuck sensor (0: off)."""
    glitch_m: float = field(
        metadata=param("FS_GLITCH_M", "depth jump rejected beyond, m", gt=0.0, le=10.0)
    )
    """A depth further than this from the estimate's prediction for the sample is a glitch: not
    fed to the observer, counted."""
    glitch_max: int = field(
        metadata=param("FS_GLITCH_MAX", "glitches in a row: sensor failsafe", ge=1, le=100)
    )
    """This many glitches in a row are the SENSOR failsafe."""

    # ---- the board's health (docs/board.md) ----------------------------------------------
    health_timeout_s: float = field(
        metadata=param("FS_HEALTH_TOUT", "board health reports lost after, s", gt=0.0, le=60.0)
    )
    """Battery, leak and hull reports older than this (board time) are lost: surface."""
    leak_action: str = field(
        metadata=param("FS_LEAK_ENABLE", "leak: " + ", ".join(ACTIONS), choices=ACTIONS)
    )
    battery_low_v: float = field(
        metadata=param("BATT_LOW_VOLT", "battery low below, V (0: off)", ge=0.0, le=100.0)
    )
    battery_critical_v: float = field(
        metadata=param("BATT_CRT_VOLT", "battery critical below, V (0: off)", ge=0.0, le=100.0)
    )
    battery_timer_s: float = field(
        metadata=param("BATT_LOW_TIMER", "battery below a level for, s", ge=0.0, le=120.0)
    )
    """The filtered voltage must stay below a level this long (a thrust surge sags it)."""
    battery_low_action: str = field(
        metadata=param("BATT_FS_LOW_ACT", "battery low: " + ", ".join(ACTIONS), choices=ACTIONS)
    )
    battery_critical_action: str = field(
        metadata=param(
            "BATT_FS_CRT_ACT",
            "battery critical: " + ", ".join(CRITICAL_ACTIONS),
            choices=CRITICAL_ACTIONS,
        )
    )
    temperature_max_c: float = field(
        metadata=param("FS_TEMP_MAX", "hull temperature above, °C", gt=0.0, le=150.0)
    )
    temperature_action: str = field(
        metadata=param("FS_TEMP_ENABLE", "hull hot: " + ", ".join(ACTIONS), choices=ACTIONS)
    )
    thruster_action: str = field(
        metadata=param("FS_ESC_ENABLE", "thruster failed: " + ", ".join(ACTIONS), choices=ACTIONS)
    )
    thruster_rpm_min: float = field(
        metadata=param("FS_ESC_RPM", "thrusters judged when commanded over, rpm", gt=0.0)
    )
    thruster_follow: float = field(
        metadata=param("FS_ESC_RATIO", "a thruster follows above this share", gt=0.0, lt=1.0)
    )
    """The measured speed, in the commanded direction, over the commanded: below it the thruster
    does not follow (stalled, disconnected, reversed)."""
    thruster_timeout_s: float = field(
        metadata=param(
            "FS_ESC_TOUT",
            "thruster not following for, s",
            advised=(0.5, 60.0, "a thruster spinning up or reversing lags its command"),
            gt=0.0,
            le=60.0,
        )
    )
    thruster_check_required: bool = field(
        metadata=param("FS_ESC_CHECK", "arming needs a passed thruster check")
    )

    # ---- the operating envelope ------------------------------------------------------------
    pitch_max_deg: float = field(
        metadata=param("FS_PITCH_MAX", "surface when |pitch| above, deg", gt=0.0, le=90.0)
    )
    roll_max_deg: float = field(
        metadata=param("FS_ROLL_MAX", "surface when |roll| above, deg", gt=0.0, le=180.0)
    )
    vertical_rate_max_m_s: float = field(
        metadata=param("FS_VRATE_MAX", "surface when vertical rate above, m/s (0: off)", ge=0.0)
    )
    envelope_timeout_s: float = field(
        metadata=param("FS_ENV_TOUT", "outside the envelope for, s", ge=0.0, le=60.0)
    )
    """Pitch, roll or vertical rate beyond its limit this long (not a single noisy sample)."""
    dive_time_max_s: float = field(
        metadata=param("FS_DIVE_TIME", "surface after a dive of, s (0: off)", ge=0.0)
    )
    """From arming; a mission whose holds alone take longer is refused at the start."""
    item_timeout_s: float = field(
        metadata=param("FS_ITEM_TOUT", "a set-point not reached within, s (0: off)", ge=0.0)
    )
    estimator_error_m: float = field(
        metadata=param("FS_EST_ERR", "estimate diverged beyond, m", gt=0.0, le=100.0)
    )
    """The depth innovation (measured minus predicted) beyond this for FS_EST_TOUT: the
    estimate no longer follows the vehicle."""
    estimator_timeout_s: float = field(
        metadata=param("FS_EST_TOUT", "estimate diverged for, s", gt=0.0, le=60.0)
    )
    log_action: str = field(
        metadata=param("FS_LOG_ENABLE", "logging failed: " + ", ".join(ACTIONS), choices=ACTIONS)
    )

    # ---- the emergency ascent --------------------------------------------------------------
    ascent_rate_m_s: float = field(
        metadata=param("FS_ASC_RATE", "surfacing: rising slower than, m/s", gt=0.0, le=2.0)
    )
    ascent_window_s: float = field(
        metadata=param(
            "FS_ASC_TOUT",
            "surfacing: judged over, s",
            advised=(
                3.0,
                120.0,
                "the thrusters take seconds to slew; a long wait lets a leak add weight",
            ),
            gt=0.0,
            le=600.0,
        )
    )
    """The mean ascent rate over this window, below FS_ASC_RATE: the ascent goes a step further
    (reverse thrust, then the drop-weight)."""
    reverse_thrust_n: float = field(
        metadata=param("FS_ASC_REV", "surfacing: reverse thrust per thruster, N", ge=0.0)
    )
    """Upward thrust each thruster may give in the emergency ascent (0: none), within what it
    gives in reverse at max_rpm by eq. (3)."""
    drop_weight: bool = field(metadata=param("FS_ASC_DROP", "surfacing: release the drop-weight"))
    surface_depth_m: float = field(
        metadata=param("FS_SURF_DEPTH", "at the surface above, m", gt=0.0, le=10.0)
    )
    """Shallower than this the vehicle is at the surface: the ascent is done, arming allowed."""
    depth_margin_m: float = field(
        metadata=param(
            "FS_DEPTH_MARGIN", "warn of a mission within this of FS_MAX_DEPTH, m", ge=0.0, le=10.0
        )
    )
    """A mission whose deepest band ends closer than this to FS_MAX_DEPTH is stored with a
    warning: the controller's overshoot past a set-point can reach the depth failsafe."""
