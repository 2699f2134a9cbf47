"""One definition of every range: what the config loader accepts, the parameter table accepts.

Np 500, Nc 40, max_iter 200 000, r_w 20 000 and du_max 50 N would pass a loader without ranges
and then stop ``autopilot`` with a traceback (exit 1, which systemd retries). Each is refused
by the loader, and a property test checks that the loader and the table agree on
every parameter, alone and in combination.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import subprocess
import sys
import typing
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from autopilot.config import VehicleConfig, load_config
from autopilot.config.control import Tuning
from autopilot.config.fields import param
from autopilot.core.vehicle import assembly
from autopilot.core.vehicle.params import INT, TUNING_PARAM, ParamDef, ParamTable, field_params
from autopilot.errors import ConfigError
from autopilot_tools.ground.gcs import GroundStation
from autopilot_tools.ground.missionfile.yamlfile import load_yaml_mission
from autopilot_tools.processes import running_daemon, stop_cleanly
from sitl.closed_loop import closed_loop
from tests.support import CONFIG_PATH, ROOT

GOOD = CONFIG_PATH.read_text()
BASE = yaml.safe_load(GOOD)
ACTIVE = BASE["controller"]["tuning"]
TUNING_PATH = ("controller", "tunings", ACTIVE)
GROUP_PATHS = {
    "tuning": TUNING_PATH,
    # The MPC_DA_* of a paper tuning are the config's first drag-aware tuning's settings.
    "drag_aware": ("controller", "tunings", "drag_aware", "drag_aware"),
    "solver": ("controller", "solver"),
    "limits": ("limits",),
    "failsafe": ("failsafe",),
}
START_TIMEOUT_S = 30.0
TANK_TEST = load_yaml_mission(ROOT / "configs" / "missions" / "tank_test.yaml")

HOSTILE_VALUES = [
    # (what, the line as shipped, the hostile line, key named, parameter)
    ("Np 500", "      np: 60\n", "      np: 500\n", "controller.tunings.aggressive.np", "MPC_NP"),
    ("Nc 40", "      nc: 8\n", "      nc: 40\n", "controller.tunings.aggressive.nc", "MPC_NC"),
    (
        "max_iter 200 000",
        "    max_iter: 4000 ",
        "    max_iter: 200000 ",
        "controller.solver.max_iter",
        "MPC_MAXITER",
    ),
    (
        "r_w 20 000",
        "      r_w: 0.5\n",
        "      r_w: 20000.0\n",
        "controller.tunings.aggressive.r_w",
        "MPC_RW",
    ),
    (
        "du_max 50 N",
        "  du_max_n: [2.0, 2.0]",
        "  du_max_n: [2.0, 50.0]",
        "limits.du_max_n.1",
        "LIM_DUMAX_R",
    ),
]


def _write(tmp_path: Path, text: str, name: str = "vehicle.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _line_of(text: str, fragment: str) -> int:
    return next(i for i, line in enumerate(text.splitlines(), 1) if fragment.strip() in line)


@pytest.mark.parametrize(
    ("what", "old", "new", "key", "name"), HOSTILE_VALUES, ids=[v[0] for v in HOSTILE_VALUES]
)
def test_hostile_values_are_refused_by_the_loader_with_key_and_line(
    tmp_path: Path, what: str, old: str, new: str, key: str, name: str, config: VehicleConfig
) -> None:
    assert old in GOOD, f"{what}: the shipped file changed"
    text = GOOD.replace(old, new, 1)
    with pytest.raises(ConfigError) as caught:
        load_config(_write(tmp_path, text))
    assert caught.value.key == key
    assert caught.value.line == _line_of(text, new)
    # The table refuses the same value, naming its parameter.
    table = ParamTable(config)
    value = yaml.safe_load(new.strip().split(":", 1)[1])
    value = value[1] if isinstance(value, list) else value
    _, reason = table.propose(table.defaults(), name, float(value))
    assert reason is not None and reason.startswith(f"{name}:"), reason


@pytest.mark.parametrize(
    ("what", "old", "new", "key", "name"), HOSTILE_VALUES, ids=[v[0] for v in HOSTILE_VALUES]
)
def test_the_service_exits_2_naming_file_line_and_key(
    tmp_path: Path, what: str, old: str, new: str, key: str, name: str
) -> None:
    text = GOOD.replace(old, new, 1)
    path = _write(tmp_path, text)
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
        timeout=60,
        cwd=ROOT,
        check=False,
    )
    assert done.returncode == 2, done.stderr
    assert f"{path}:{_line_of(text, new)}: {key}:" in done.stderr
    assert "Traceback" not in done.stderr


def test_the_largest_values_the_loader_accepts_start_the_service(tmp_path: Path) -> None:
    """Np 300, Nc 30, 100 000 iterations, r_w 1e4 and du_max at the thrusters' 19.17 N: the
    service starts and serves them as its parameters (before, the table refused Np > 300)."""
    config = load_config(CONFIG_PATH)
    top = math.floor(config.max_thrust_n() * 100) / 100
    text = (
        GOOD.replace("      np: 60\n", "      np: 300\n", 1)
        .replace("      nc: 8\n", "      nc: 30\n", 1)
        .replace("    max_iter: 4000 ", "    max_iter: 100000 ", 1)
        .replace("      r_w: 0.5\n", "      r_w: 10000.0\n", 1)
        .replace("  du_max_n: [2.0, 2.0]", f"  du_max_n: [{top}, {top}]", 1)
    )
    path = _write(tmp_path, text)
    gcs = GroundStation()
    try:
        with running_daemon(1, gcs.port, tmp_path, config=path) as daemon:
            hb = gcs.wait("HEARTBEAT", START_TIMEOUT_S)
            assert hb is not None, daemon.log()
            values = gcs.params()
            assert (values["MPC_NP"], values["MPC_NC"], values["MPC_MAXITER"]) == (300, 30, 1e5)
            assert values["MPC_RW"] == pytest.approx(1e4)
            assert values["LIM_DUMAX_F"] == pytest.approx(top)
            stop_cleanly(daemon)
    finally:
        gcs.close()


# --- the property: loader and table agree ---------------------------------------------------


def _config_path(d: ParamDef) -> tuple[str, ...]:
    return (*GROUP_PATHS[d.group], d.field)


def _set(data: dict[str, Any], d: ParamDef, value: float) -> None:
    """Write a parameter's value where the config holds it, as the file would say it."""
    if d.name == TUNING_PARAM:
        names = list(data["controller"]["tunings"])
        data["controller"]["tuning"] = names[int(value)] if 0 <= value < len(names) else value
        return
    *parents, last = _config_path(d)
    node = data
    for key in parents:
        node = node[key]
    if d.choices:
        as_file: Any = d.choices[int(value)] if value in range(len(d.choices)) else value
    elif d.flag:
        as_file = bool(value) if value in (0.0, 1.0) else value
    elif d.kind == INT and float(value).is_integer():
        as_file = int(value)
    else:
        as_file = float(value)
    if d.index is None:
        node[last] = as_file
    else:
        node[last] = list(node[last])
        node[last][d.index] = as_file


def _loads(tmp_path: Path, data: dict[str, Any]) -> VehicleConfig | None:
    path = tmp_path / "property.yaml"
    path.write_text(yaml.safe_dump(data))
    try:
        return load_config(path)
    except ConfigError:
        return None


SHIPPED = load_config(CONFIG_PATH)
TABLE = ParamTable(SHIPPED)
SETTABLE = [d for d in TABLE.defs if d.name != TUNING_PARAM]


def _candidates(d: ParamDef) -> st.SearchStrategy[float]:
    """Values at, just inside and just outside each bound, and anything else."""
    edges = []
    for bound in (d.lo, d.hi):
        if math.isfinite(bound):
            step = 1.0 if d.kind == INT else max(abs(bound) * 1e-9, 1e-12)
            edges += [bound - step, bound, bound + step]
    edges += [0.0, -1.0, 1.0, SHIPPED.max_thrust_n(), SHIPPED.vehicle.depth_rating_m]
    anything = st.floats(-1e6, 1e6, allow_nan=False)
    if d.kind == INT:
        anything = st.integers(-(10**6), 10**6).map(float)
    return st.one_of(st.sampled_from(edges), anything)


@st.composite
def parameter_changes(draw: st.DrawFn) -> list[tuple[ParamDef, float]]:
    chosen = draw(st.lists(st.sampled_from(SETTABLE), min_size=1, max_size=3, unique=True))
    return [(d, draw(_candidates(d))) for d in chosen]


@settings(
    max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(changes=parameter_changes())
def test_the_loader_and_the_table_accept_exactly_the_same_values(
    tmp_path: Path, changes: list[tuple[ParamDef, float]]
) -> None:
    data = copy.deepcopy(BASE)
    values = TABLE.defaults()
    for d, value in changes:
        _set(data, d, value)
        values[d.name] = value
    loaded = _loads(tmp_path, data)
    resolved, reason = TABLE.build(values)
    described = ", ".join(f"{d.name}={v!r}" for d, v in changes)
    assert (loaded is not None) == (resolved is not None), f"{described}: table says {reason}"
    if loaded is not None:
        table = ParamTable(loaded)
        assert table.build(table.defaults())[1] is None


VEHICLE_KNOBS = [
    (("thrusters", "max_rpm"), st.floats(500.0, 5000.0)),
    (("vehicle", "depth_rating_m"), st.floats(0.5, 100.0)),
    (("failsafe", "max_depth_m"), st.floats(0.1, 120.0)),
    (("controller", "tunings", "balanced", "np"), st.integers(1, 400)),
    (("controller", "tunings", "conservative", "nc"), st.integers(1, 40)),
    (("limits", "u_max_n"), st.lists(st.floats(-30.0, 30.0), min_size=2, max_size=2)),
]


@settings(
    max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    picks=st.lists(
        st.sampled_from(range(len(VEHICLE_KNOBS))), min_size=1, max_size=4, unique=True
    ).flatmap(lambda idx: st.tuples(*(st.tuples(st.just(i), VEHICLE_KNOBS[i][1]) for i in idx)))
)
def test_every_config_that_loads_gives_parameters_its_table_accepts(
    tmp_path: Path, picks: tuple[tuple[int, Any], ...]
) -> None:
    """Also when the vehicle changes (max_rpm, depth rating): every tuning of every config
    that loads is a parameter set its own table accepts, so the service starts."""
    data = copy.deepcopy(BASE)
    for index, value in picks:
        *parents, last = VEHICLE_KNOBS[index][0]
        node = data
        for key in parents:
            node = node[key]
        node[last] = value
    loaded = _loads(tmp_path, data)
    if loaded is None:
        return
    table = ParamTable(loaded)
    defaults = table.defaults()
    assert table.build(defaults)[1] is None
    for i in range(len(table.tuning_names)):
        assert table.propose(defaults, TUNING_PARAM, float(i))[1] is None


def test_a_parameter_is_declared_once_in_the_config_and_appears_in_the_table() -> None:
    names = [d.name for d in TABLE.defs]
    assert names[0] == TUNING_PARAM
    assert len(names) == len(set(names)) and all(len(n) <= 16 for n in names)
    for d in SETTABLE:
        assert d.group and d.field, d
    np_ = TABLE.by_name["MPC_NP"]
    assert (np_.lo, np_.hi, np_.kind) == (1, 300, INT)
    assert TABLE.by_name["LIM_DUMAX_F"].lo_open and TABLE.by_name["LIM_DUMIN_R"].hi_open


@pytest.mark.parametrize(
    ("name", "value", "words"),
    [
        ("MPC_NC", 61.0, "outside"),
        ("LIM_UMIN_F", 11.0, "exceeds u_max"),
        ("LIM_UMAX_R", 25.0, "eq. (3)"),
        ("LIM_DUMIN_F", -25.0, "eq. (3)"),
        ("FS_MAX_DEPTH", 60.0, "depth rating"),
    ],
)
def test_cross_field_refusals_name_the_parameter(name: str, value: float, words: str) -> None:
    _, reason = TABLE.propose(TABLE.defaults(), name, value)
    assert reason is not None and reason.startswith(f"{name}:") and words in reason, reason


def test_nc_beyond_np_names_nc(config: VehicleConfig) -> None:
    values = {**TABLE.defaults(), "MPC_NP": 10.0}
    _, reason = TABLE.propose(values, "MPC_NC", 12.0)
    assert reason is not None and reason.startswith("MPC_NC:") and "exceeds" in reason


# --- every field at its bounds: what loads, flies ---------------------------------------------

MODEL_SECTIONS = ("vehicle", "thrusters", "controller")
FLY_SAMPLES = 20


def _numeric_fields(cls: type, path: tuple[str, ...]) -> list[tuple[tuple[str, ...], Any]]:
    """(path in the file, metadata) of every number or pair of numbers under ``cls``."""
    found = []
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        if dataclasses.is_dataclass(tp) and isinstance(tp, type):
            found += _numeric_fields(tp, (*path, f.name))
        elif f.name == "tunings":
            found += _numeric_fields(Tuning, (*path, f.name, ACTIVE))
        elif tp in (int, float) or typing.get_args(tp) in ((float, float), (int, int)):
            found.append(((*path, f.name), f.metadata))
    return found


def _edges(meta: Any) -> list[float]:
    """Each declared bound, or an absurd value on a side with none."""
    values = [float(meta[k]) for k in ("gt", "ge", "lt", "le") if k in meta]
    values = [
        v + (1e-9 * max(1.0, abs(v)) if k == "gt" else 0.0)
        for k, v in zip([k for k in ("gt", "ge", "lt", "le") if k in meta], values, strict=True)
    ]
    if "gt" not in meta and "ge" not in meta:
        values.append(-1e300)
    if "lt" not in meta and "le" not in meta:
        values.append(1e300)
    return [*values, 1e-300]


MODEL_FIELDS = [
    (path, meta)
    for path, meta in _numeric_fields(VehicleConfig, ())
    if path[0] in MODEL_SECTIONS and "solver" not in path
]


@pytest.mark.parametrize(("path", "meta"), MODEL_FIELDS, ids=[".".join(p) for p, _ in MODEL_FIELDS])
def test_a_model_value_at_its_bounds_loads_and_flies_or_is_refused(
    tmp_path: Path, path: tuple[str, ...], meta: Any
) -> None:
    """Before, ρ = 1e300, m_z = 1e-300, a 1e-300 s sample or q_ob = 1e300 loaded and then
    stopped the service building its model ("A has non-finite entries"). Every field of the
    model now has plausible bounds; at each, a config that loads builds its parameters and its
    controller and flies offline."""
    for value in _edges(meta):
        data = copy.deepcopy(BASE)
        node = data
        for key in path[:-1]:
            node = node[key]
        shipped = node.get(path[-1], value)  # a field with a default may be left out
        as_file: Any = int(value) if isinstance(shipped, int) and abs(value) < 2**62 else value
        node[path[-1]] = [as_file, as_file] if isinstance(shipped, list) else as_file
        loaded = _loads(tmp_path, data)
        if loaded is None:
            continue
        table = ParamTable(loaded)
        resolved, reason = table.build(table.defaults())
        assert resolved is not None, f"{path}={value}: {reason}"
        assembly.controller(loaded, resolved)
        flown_s = FLY_SAMPLES * loaded.controller.sample_time_s
        samples = list(closed_loop(loaded, TANK_TEST, max_duration_s=flown_s))
        assert samples, f"{path}={value}"


def test_a_new_field_declared_with_param_becomes_a_parameter_of_its_kind() -> None:
    """What another tuning field gets by its declaration alone (a synthetic dataclass here)."""

    @dataclasses.dataclass(frozen=True)
    class Formulation:
        horizon: int = dataclasses.field(metadata=param("MPC_H", "horizon", ge=2, le=9))
        gains: tuple[float, float] = dataclasses.field(
            metadata=param(("MPC_GA", "MPC_GB"), "gains", gt=0.0, lt=1.0)
        )
        kind: str = dataclasses.field(metadata=param("MPC_KIND", "kind", choices=("a", "b")))
        soft: bool = dataclasses.field(metadata=param("MPC_SOFT", "soft limits"))
        label: str = "not a parameter"

    defs = {d.name: d for d in field_params("tuning", Formulation)}
    assert list(defs) == ["MPC_H", "MPC_GA", "MPC_GB", "MPC_KIND", "MPC_SOFT"]
    assert (defs["MPC_H"].kind, defs["MPC_H"].lo, defs["MPC_H"].hi) == (INT, 2, 9)
    assert defs["MPC_GB"].index == 1 and defs["MPC_GB"].lo_open and defs["MPC_GB"].hi_open
    assert defs["MPC_KIND"].choices == ("a", "b") and defs["MPC_KIND"].hi == 1
    assert defs["MPC_SOFT"].flag and defs["MPC_SOFT"].check(2.0) is not None
    assert defs["MPC_GA"].check(1.0) is not None and defs["MPC_GA"].check(0.5) is None
    with pytest.raises(TypeError, match="longer than 16"):

        @dataclasses.dataclass(frozen=True)
        class TooLong:
            x: float = dataclasses.field(metadata=param("MPC_A_VERY_LONG_NAME", "x"))

        field_params("tuning", TooLong)


def test_the_envelope_formulation_is_refused_on_a_vehicle_without_the_vertical_plane(
    config: VehicleConfig,
) -> None:
    hover_tunings = {n: t for n, t in config.controller.tunings.items() if n != "envelope"}
    hover = dataclasses.replace(
        config,
        vertical_plane=None,
        controller=dataclasses.replace(config.controller, tunings=hover_tunings),
    )
    table = ParamTable(hover)
    _, reason = table.propose(table.defaults(), "MPC_FORM", 2.0)
    assert reason == "MPC_FORM: formulation envelope needs controller.envelope and vertical_plane"
    values, reason = TABLE.propose(TABLE.defaults(), "MPC_FORM", 2.0)
    assert reason is None, "the shipped vehicle has both"
    resolved, _ = TABLE.build(values)
    assert resolved is not None and resolved.tuning.formulation == "envelope"
