"""The typed config loader: the shipped file loads; every kind of bad file is refused clearly."""

from __future__ import annotations

import dataclasses
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from autopilot.config import VehicleConfig, load_config
from autopilot.config.service import LogRetention
from autopilot.errors import ConfigError
from autopilot.typedyaml.building import Invalid
from tests.support import CONFIG_PATH

GOOD = CONFIG_PATH.read_text()


def test_shipped_config_has_the_papers_values(config: VehicleConfig) -> None:
    v = config.vehicle
    assert (v.rho_kg_m3, v.ref_area_m2, v.mass_heave_kg, v.inertia_pitch_kg_m2) == (
        1000.0,
        0.08,
        167.5,
        70.0,
    )
    assert (v.weight_n, v.k_z, v.k_q, v.x_front_m, v.x_rear_m) == (
        540.0,
        0.0862,
        0.0131,
        0.55,
        -0.49,
    )
    paper = {n: t for n, t in config.controller.tunings.items() if t.formulation == "paper"}
    assert {n: (t.np, t.nc, t.r_w, t.r_o) for n, t in paper.items()} == {
        "aggressive": (60, 8, 0.5, 50.0),
        "balanced": (80, 8, 4.0, 50.0),
        "conservative": (100, 8, 8.0, 50.0),
    }
    assert all(t.drag_aware is None for t in paper.values())
    assert config.controller.tuning == "aggressive", "the paper's formulation stays the default"
    assert config.limits.u_min_n == (0.7, 0.7)
    assert config.limits.u_max_n == (10.0, 10.0)
    assert config.limits.du_max_n == (2.0, 2.0)
    assert config.controller.sample_time_s == 0.1


def test_every_value_in_the_shipped_file_says_where_it_comes_from() -> None:
    """A value line carries its source as a comment, or sits in a block whose header does."""
    lines = GOOD.splitlines()

    def indent(line: str) -> int:
        return len(line) - len(line.lstrip())

    def commented(index: int) -> bool:
        if "#" in lines[index]:
            return True
        for parent in range(index - 1, -1, -1):
            if lines[parent].strip() and indent(lines[parent]) < indent(lines[index]):
                return commented(parent)
        return False

    for index, line in enumerate(lines):
        body = line.split("#", 1)[0]
        if ":" in body and body.split(":", 1)[1].strip():
            assert commented(index), f"line {index + 1} gives no source: {line}"


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    return path


BAD_CASES = [
    (
        "sternplane range without zero",
        "    min_deg: -29.0 ",
        "    min_deg: 5.0 ",
        "vertical_plane.sternplanes.min_deg",
        "min_deg < 0 < max_deg",
    ),
    (
        "propeller dead band above its range",
        "    dead_band_setpoint: 10.0 ",
        "    dead_band_setpoint: 30.0 ",
        "vertical_plane.propeller.dead_band_setpoint",
        "below max_setpoint",
    ),
    (
        "thrust deduction of the whole thrust",
        "    thrust_deduction: 0.5 ",
        "    thrust_deduction: 1.0 ",
        "vertical_plane.propeller.thrust_deduction",
        "less than 1.0",
    ),
    (
        "a propeller that turns power into nothing",
        "    efficiency: 0.42 ",
        "    efficiency: 0.0 ",
        "simulator.propeller.efficiency",
        "greater than 0.0",
    ),
    # (description, replace this, with this, key named in the error, words in the reason)
    ("unknown key", "  k_q: 0.0131 ", "  k_qq: 0.0131 ", "vehicle.k_qq", "unknown key"),
    (
        "missing key",
        "  weight_n: 540.0            # Table 1, W\n",
        "",
        "vehicle.weight_n",
        "missing",
    ),
    (
        "wrong type",
        "  mass_heave_kg: 167.5 ",
        "  mass_heave_kg: heavy ",
        "vehicle.mass_heave_kg",
        "number",
    ),
    ("NaN", "  mass_heave_kg: 167.5 ", "  mass_heave_kg: .nan ", "vehicle.mass_heave_kg", "finite"),
    ("infinite", "  k_z: 0.0862 ", "  k_z: .inf ", "vehicle.k_z", "finite"),
    (
        "non-positive mass",
        "  mass_heave_kg: 167.5 ",
        "  mass_heave_kg: 0.0 ",
        "vehicle.mass_heave_kg",
        "at least 0.1",
    ),
    ("bool for a number", "  weight_n: 540.0 ", "  weight_n: true ", "vehicle.weight_n", "number"),
    (
        "Nc > Np",
        "      np: 60\n      nc: 8\n",
        "      np: 6\n      nc: 8\n",
        "controller.tunings.aggressive.nc",
        "exceeds",
    ),
    ("u_min > u_max", "u_min_n: [0.7, 0.7]", "u_min_n: [0.7, 12.0]", "limits.u_min_n.1", "exceeds"),
    (
        "wrong list length",
        "u_max_n: [10.0, 10.0]",
        "u_max_n: [10.0]",
        "limits.u_max_n",
        "2 entries",
    ),
    (
        "rate limit sign",
        "du_min_n: [-2.0, -2.0]",
        "du_min_n: [2.0, -2.0]",
        "limits.du_min_n.0",
        "less than 0",
    ),
    (
        "rate limit sign, du_max",
        "du_max_n: [2.0, 2.0]",
        "du_max_n: [2.0, 0.0]",
        "limits.du_max_n.1",
        "greater than 0",
    ),
    (
        "rate limit beyond the thrusters",
        "du_max_n: [2.0, 2.0]",
        "du_max_n: [50.0, 2.0]",
        "limits.du_max_n.0",
        "eq. (3)",
    ),
    (
        "unknown tuning",
        "  tuning: aggressive ",
        "  tuning: reckless ",
        "controller.tuning",
        "unknown tuning",
    ),
    (
        "integer horizon",
        "      np: 60\n",
        "      np: 60.5\n",
        "controller.tunings.aggressive.np",
        "integer",
    ),
    ("duplicate key", "  k_z: 0.0862 ", "  k_z: 0.0862\n  k_z: 0.09 ", "vehicle.k_z", "duplicate"),
    (
        "unreachable thrust",
        "  max_rpm: 2500.0 ",
        "  max_rpm: 1000.0 ",
        "limits.u_max_n.0",
        "at max_rpm 1000",
    ),
    (
        "maximum depth beyond the rating",
        "  max_depth_m: 3.8 ",
        "  max_depth_m: 60.0 ",
        "failsafe.max_depth_m",
        "depth rating",
    ),
    (
        "gravity slip",
        "  gravity_m_s2: 9.80665      # standard gravity, for depth",
        "  gravity_m_s2: 98.0665      # standard gravity, for depth",
        "service.gravity_m_s2",
        "at most 9.9",
    ),
    (
        "absurd density",
        "  rho_kg_m3: 1000.0 ",
        "  rho_kg_m3: 1.0e+300 ",
        "vehicle.rho_kg_m3",
        "at most",
    ),
    (
        "no log size",
        "    max_total_mb: 2000.0 ",
        "    max_total_mb: 0.0 ",
        "service.log_retention.max_total_mb",
        "greater than 0",
    ),
    (
        "log age as words",
        "    max_age_days: 90.0 ",
        "    max_age_days: ninety ",
        "service.log_retention.max_age_days",
        "number",
    ),
    (
        "log checks back to back",
        "    check_interval_s: 60.0 ",
        "    check_interval_s: 0.0 ",
        "service.log_retention.check_interval_s",
        "at least 0.1",
    ),
    (
        "log free space misspelt",
        "    min_free_mb: 500.0 ",
        "    min_free: 500.0 ",
        "service.log_retention.min_free",
        "unknown key",
    ),
    (
        "no depth rating",
        "  depth_rating_m: 50.0 ",
        "  depth_rating: 50.0 ",
        "vehicle.depth_rating",
        "unknown key",
    ),
]


@pytest.mark.parametrize(
    ("what", "old", "new", "key", "words"), BAD_CASES, ids=[c[0] for c in BAD_CASES]
)
def test_bad_file_names_file_key_line_and_reason(
    tmp_path: Path, what: str, old: str, new: str, key: str, words: str
) -> None:
    assert old in GOOD, f"test case {what!r} no longer matches the shipped file"
    path = _write(tmp_path, GOOD.replace(old, new, 1))
    with pytest.raises(ConfigError) as caught:
        load_config(path)
    err = caught.value
    assert err.file == str(path)
    assert err.key == key
    assert words in err.reason
    assert err.line is not None and err.line >= 1
    assert str(path) in str(err) and key in str(err)


def test_a_rate_limit_error_names_its_own_key_and_line(tmp_path: Path) -> None:
    """A bad du_max is reported as its own key on its own line, not as du_min's."""
    text = GOOD.replace("du_max_n: [2.0, 2.0]", "du_max_n: [-2.0, 2.0]", 1)
    with pytest.raises(ConfigError) as caught:
        load_config(_write(tmp_path, text))
    du_max_line = next(i for i, line in enumerate(text.splitlines(), 1) if "du_max_n" in line)
    assert (caught.value.key, caught.value.line) == ("limits.du_max_n.0", du_max_line)


def test_the_failsafe_depth_is_bounded_by_the_vehicle_not_by_the_simulators_tank(
    tmp_path: Path,
) -> None:
    """A 10 m FS_MAX_DEPTH in a config whose simulated tank is 4 m deep is a vehicle setting
    (before, the loader refused it as 'below the 4 m floor')."""
    text = GOOD.replace("  max_depth_m: 3.8 ", "  max_depth_m: 10.0 ", 1)
    config = load_config(_write(tmp_path, text))
    assert config.failsafe.max_depth_m == 10.0 and config.simulator.tank_depth_m == 4.0
    assert config.vehicle.depth_rating_m == 50.0


def test_error_line_points_at_the_offending_key(tmp_path: Path) -> None:
    text = GOOD.replace("  mass_heave_kg: 167.5 ", "  mass_heave_kg: -1.0 ", 1)
    expected = next(i for i, line in enumerate(text.splitlines(), 1) if "mass_heave_kg" in line)
    with pytest.raises(ConfigError) as caught:
        load_config(_write(tmp_path, text))
    assert caught.value.line == expected


@pytest.mark.parametrize(
    ("text", "words"),
    [("", "empty"), ("vehicle: [1, 2\n", "not valid YAML"), ("- 1\n- 2\n", "expected a mapping")],
)
def test_unparseable_files(tmp_path: Path, text: str, words: str) -> None:
    with pytest.raises(ConfigError, match=words):
        load_config(_write(tmp_path, text))


def test_missing_file_is_a_config_error(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(tmp_path / "nope.yaml")


def test_loaded_values_are_finite_floats(config: VehicleConfig) -> None:
    assert all(math.isfinite(x) for x in config.limits.u_max_n)


def test_command_line_exits_2_naming_file_and_key(tmp_path: Path) -> None:
    path = _write(tmp_path, GOOD.replace("  mass_heave_kg: 167.5 ", "  mass_heave_kg: -3 ", 1))
    proc = subprocess.run(
        [sys.executable, "-m", "autopilot_tools.bench.cli", "--config", str(path), "--steps", "10"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 2
    assert str(path) in proc.stderr and "vehicle.mass_heave_kg" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_anchors_aliases_and_merge_keys_within_the_limits_still_load(tmp_path: Path) -> None:
    text = GOOD.replace("    aggressive:\n", "    aggressive: &base\n", 1).replace(
        "    balanced:\n      np: 80\n      nc: 8\n      r_w: 4.0\n      r_o: 50.0\n"
        "      output_weights: [1.0, 1.0]\n",
        "    balanced:\n      <<: *base\n      np: 80\n      r_w: 4.0\n",
        1,
    )
    assert "<<: *base" in text
    balanced = load_config(_write(tmp_path, text)).controller.tunings["balanced"]
    assert (balanced.np, balanced.nc, balanced.r_w, balanced.r_o) == (80, 8, 4.0, 50.0)


@pytest.mark.parametrize(
    ("text", "line", "words"),
    [
        ("vehicle:\n  k: " + "[" * 40 + "]" * 40 + "\n", 2, "nested more than 32"),
        (
            "a: &a [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]\n"
            + "".join(
                f"{chr(98 + i)}: &{chr(98 + i)} [{', '.join(['*' + chr(97 + i)] * 10)}]\n"
                for i in range(5)
            ),
            5,
            "more than 100000 nodes",
        ),
        ("a: &a 1\nb: [" + ", ".join(["*a"] * 101) + "]\n", 2, "more than 100 aliases"),
        ("vehicle:\n  k_z: 1\x00\n", 2, "not allowed"),
        ("vehicle:\n  k_z: " + "9" * 5000 + "\n", 2, "cannot be read"),
        ("x: 1\n---\nx: 2\n", 2, "single document"),
        ("x: !!python/object/apply:os.getpid []\n", 1, "constructor"),
    ],
)
def test_parse_limits_and_unreadable_values_name_the_line(
    tmp_path: Path, text: str, line: int, words: str
) -> None:
    with pytest.raises(ConfigError) as caught:
        load_config(_write(tmp_path, text))
    assert caught.value.line == line, caught.value
    assert words in caught.value.reason


def test_an_exponent_without_a_dot_gets_a_hint(tmp_path: Path) -> None:
    """YAML 1.1 (PyYAML) reads 1e3 and 1.0e3 as text; the error says why 'not a number'."""
    text = GOOD.replace("  weight_n: 540.0 ", "  weight_n: 5.4e+2 ", 1)
    assert load_config(_write(tmp_path, text)).vehicle.weight_n == 540.0
    for written in ("54e1", "5.4e2"):
        text = GOOD.replace("  weight_n: 540.0 ", f"  weight_n: {written} ", 1)
        with pytest.raises(ConfigError, match=re.escape("a dot and a sign, 1.0e+3")):
            load_config(_write(tmp_path, text))


def test_an_integer_too_large_for_a_float_is_not_finite(tmp_path: Path) -> None:
    text = GOOD.replace("  weight_n: 540.0 ", "  weight_n: " + "9" * 400 + " ", 1)
    with pytest.raises(ConfigError) as caught:
        load_config(_write(tmp_path, text))
    assert caught.value.key == "vehicle.weight_n" and "finite" in caught.value.reason
    assert len(str(caught.value)) < 300, "the value is shortened in the message"


def test_a_device_or_a_fifo_is_refused_without_reading_it(tmp_path: Path) -> None:
    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)
    for path in (Path("/dev/zero"), fifo, tmp_path):
        with pytest.raises(ConfigError, match="cannot read file"):
            load_config(path)
    big = _write(tmp_path, GOOD + "#" * (1 << 20))
    with pytest.raises(ConfigError, match="larger than"):
        load_config(big)


def test_a_config_whose_model_cannot_be_built_exits_2_not_1(tmp_path: Path) -> None:
    """ρ = 1e300 loaded, then the service stopped building its model with a traceback and
    exit 1 ("A has non-finite entries"), which systemd retries."""
    path = _write(tmp_path, GOOD.replace("  rho_kg_m3: 1000.0 ", "  rho_kg_m3: 1.0e+300 ", 1))
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "autopilot",
            "--config",
            str(path),
            "--state-dir",
            str(tmp_path / "state"),
            "--log-dir",
            str(tmp_path / "logs"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert done.returncode == 2, done.stderr
    assert f"{path}:" in done.stderr and "vehicle.rho_kg_m3" in done.stderr
    assert "Traceback" not in done.stderr


def test_a_drag_aware_tuning_needs_its_settings(config: VehicleConfig, tmp_path: Path) -> None:
    text = CONFIG_PATH.read_text()
    start = text.index("      drag_aware:            # chosen by a search")
    end = text.index("\n", text.index("        iterations: 1")) + 1
    path = tmp_path / "missing.yaml"
    path.write_text(text[:start] + text[end:])
    with pytest.raises(ConfigError, match=r"tunings\.drag_aware\.formulation.*needs"):
        load_config(path)
    path.write_text(
        text.replace("      formulation: drag_aware\n", "      formulation: blocked\n", 1)
    )
    with pytest.raises(ConfigError, match=r"formulation.*blocked"):
        load_config(path)
    aggressive = config.controller.tunings["aggressive"]
    with pytest.raises(Invalid, match="needs its drag_aware settings"):
        dataclasses.replace(aggressive, formulation="drag_aware").validate()
    settings = config.controller.tunings["drag_aware"].drag_aware
    dataclasses.replace(aggressive, drag_aware=settings).validate()  # ignored by the paper's


def test_log_retention_ships_its_defaults_and_an_older_file_gets_them(
    config: VehicleConfig, tmp_path: Path
) -> None:
    assert config.service.log_retention == LogRetention()
    start = GOOD.index("  log_retention:")
    end = GOOD.index("\n\n", start)
    without = load_config(_write(tmp_path, GOOD[:start] + GOOD[end + 1 :]))
    assert without.service.log_retention == LogRetention()
    off = GOOD.replace("    max_total_mb: 2000.0 ", "    max_total_mb: null ", 1).replace(
        "    max_age_days: 90.0 ", "    max_age_days: null ", 1
    )
    retention = load_config(_write(tmp_path, off)).service.log_retention
    assert retention.max_total_mb is None and retention.max_age_days is None


def test_the_autopilot_exits_2_on_a_bad_log_limit_naming_file_line_and_key(
    tmp_path: Path,
) -> None:
    text = GOOD.replace("    max_total_mb: 2000.0 ", "    max_total_mb: -5.0 ", 1)
    path = _write(tmp_path, text)
    line = next(i for i, row in enumerate(text.splitlines(), 1) if "max_total_mb" in row)
    proc = subprocess.run(
        [sys.executable, "-m", "autopilot", "--config", str(path)],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
        cwd=tmp_path,
    )
    assert proc.returncode == 2
    expected = f"{path}:{line}: service.log_retention.max_total_mb: must be greater than 0"
    assert expected in proc.stderr
    assert "Traceback" not in proc.stderr


def test_the_vertical_plane_is_optional_and_a_file_without_it_is_hover_only(
    config: VehicleConfig, tmp_path: Path
) -> None:
    plane = config.vertical_plane
    assert plane is not None
    assert (plane.surge.mass_kg, plane.surge.added_mass_kg, plane.surge.drag_kg_m) == (
        79.2,
        3.469,
        29.98,
    )
    assert (plane.sternplanes.min_deg, plane.sternplanes.max_deg) == (-29.0, 30.0)
    start = GOOD.index("\nvertical_plane:")
    end = GOOD.index("\n\n", start + 1)
    with pytest.raises(ConfigError, match=r"controller\.tunings\.envelope\.formulation: .*needs"):
        load_config(_write(tmp_path, GOOD[:start] + GOOD[end:]))
    first = GOOD.index("\n    envelope:                # beyond the paper")
    last = GOOD.index("\n", GOOD.index("output_weights", first))
    hover = GOOD[:first] + GOOD[last:start] + GOOD[end:]
    without = load_config(_write(tmp_path, hover))
    assert without.vertical_plane is None
    tunings = load_config(CONFIG_PATH).controller.tunings
    assert dataclasses.replace(
        without,
        vertical_plane=plane,
        controller=dataclasses.replace(without.controller, tunings=tunings),
    ) == load_config(CONFIG_PATH)


def test_the_flight_config_is_the_shipped_one_with_the_envelope_active_and_speed_allowed() -> None:
    flight_path = CONFIG_PATH.with_name("delphin2_flight.yaml")
    hover = load_config(CONFIG_PATH)
    flight = load_config(flight_path)
    assert flight.controller.tuning == "envelope"
    assert flight.active_tuning().formulation == "envelope"
    assert flight.vehicle.max_speed_m_s == 1.0
    assert hover.vehicle.max_speed_m_s == 0.0, "the shipped vehicle hovers only"
    same = dataclasses.replace(
        flight,
        vehicle=hover.vehicle,
        controller=dataclasses.replace(flight.controller, tuning=hover.controller.tuning),
    )
    assert same == hover, "delphin2_flight.yaml differs from delphin2.yaml in two values only"


@pytest.mark.parametrize(
    ("speed", "plane", "words"),
    [
        ("1.1", True, r"1\.1 m/s is faster than the propeller holds .*\(1\.054 m/s"),
        ("0.5", False, r"0\.5 m/s needs the vehicle at speed \(vertical_plane\)"),
    ],
)
def test_a_top_speed_the_vehicle_cannot_hold_is_refused_with_its_key(
    tmp_path: Path, speed: str, plane: bool, words: str
) -> None:
    text = GOOD.replace("  max_speed_m_s: 0.0 ", f"  max_speed_m_s: {speed} ", 1)
    if not plane:
        first = text.index("\n    envelope:                # beyond the paper")
        last = text.index("\n", text.index("output_weights", first))
        start = text.index("\nvertical_plane:")
        text = text[:first] + text[last:start] + text[text.index("\n\n", start + 1) :]
    with pytest.raises(ConfigError, match=r":\d+: vehicle\.max_speed_m_s: " + words):
        load_config(_write(tmp_path, text))
