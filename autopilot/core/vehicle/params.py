"""The tunable parameters: their names, types, ranges, and how they map onto the controller (pure).

Ground stations see these through the MAVLink parameter protocol. A parameter set is a plain
``dict[str, float]``; :func:`ParamTable.build` turns it into the tuning, limits, solver and
failsafe settings it stands for, or says why it cannot (a value out of range, Nc > Np,
u_min > u_max …), so a bad PARAM_SET is refused before anything changes.

Nothing here declares a range. Every parameter is a field of a config dataclass that names it
in its metadata (:func:`autopilot.config.fields.param`); the table is derived from those fields, in
their order, with the loader's own bounds, and a proposed set is checked by the same
``validate`` methods and :meth:`autopilot.config.VehicleConfig.check_settings` as the file. So
a config that loads always gives a parameter set the table accepts, and a field added to one of
:data:`GROUPS` with a ``param`` in its metadata is a parameter without further code.

* ``MPC_TUNING`` selects one of the config's tunings (0, 1, 2 … in the file's order) and loads
  its values into the :class:`~autopilot.config.control.Tuning` parameters (MPC_NP … MPC_WPITCH);
  changing one of those afterwards modifies the active tuning (Table 2's parameters, section 4).
* ``MPC_FORM`` is the tuning's formulation (0 the paper's, 1 drag-aware, 2 the envelope MPC,
  which needs the config's ``controller.envelope`` and ``vertical_plane``); ``MPC_DA_*`` are the
  drag-aware settings (:class:`~autopilot.config.control.DragAwareSettings`) of a tuning that
  has them.
  A tuning without them (the paper's three) cannot be made drag-aware by MPC_FORM, as its file
  could not (select a drag-aware tuning with MPC_TUNING); there the MPC_DA_* show the config's
  first drag-aware tuning's values (:data:`DRAG_AWARE_FALLBACK` when it has none), unused.
* ``LIM_*`` are the amplitude (17) and rate (18) limits per thruster, F = front, R = rear.
* ``FS_*`` are the failsafe settings (see :class:`autopilot.config.failsafe.FailsafeParams`).
"""

from __future__ import annotations

import dataclasses
import math
import typing
from dataclasses import dataclass, replace
from typing import Any

from autopilot.config import VehicleConfig
from autopilot.config.control import DragAwareSettings, Limits, SolverSettings, Tuning
from autopilot.config.failsafe import FailsafeParams
from autopilot.config.fields import ADVISED, PARAM, PARAM_DOC, PARAM_NAME_MAX
from autopilot.typedyaml.building import Invalid

INT = "int"
FLOAT = "float"
TUNING_PARAM = "MPC_TUNING"
MAX_DEPTH_PARAM = "FS_MAX_DEPTH"
"""The failsafe's maximum depth (``failsafe.max_depth_m``), which missions are checked against."""
TUNING_GROUPS = ("tuning", "drag_aware")
"""The groups that MPC_TUNING loads from the selected tuning."""

GROUPS: tuple[tuple[str, type], ...] = (
    ("tuning", Tuning),
    ("drag_aware", DragAwareSettings),
    ("solver", SolverSettings),
    ("limits", Limits),
    ("failsafe", FailsafeParams),
)
"""The config dataclasses whose fields can be parameters, by their attribute in
:class:`Resolved`, in parameter order (after MPC_TUNING)."""

CONFIG_PATHS = {"solver": "controller.solver", "limits": "limits", "failsafe": "failsafe"}
"""Where each group sits in the config (the tuning: ``controller.tunings.<name>``)."""

DRAG_AWARE_FALLBACK = DragAwareSettings(
    depth_noise_m=0.01,
    pitch_noise_rad=0.003,
    force_noise_n=0.438,
    moment_noise_n_m=0.05,
    mass_uncertainty=0.155,
    drag_uncertainty=0.408,
    overshoot_margin_m=0.021,
    drag_slope_speed_m_s=0.1,
    iterations=1,
)
"""MPC_DA_* on a config without a drag-aware tuning: the shipped tuning's settings."""


@dataclass(frozen=True)
class ParamDef:
    name: str
    kind: str
    lo: float
    hi: float
    doc: str
    lo_open: bool = False
    """The lower bound itself is excluded (for strictly positive weights)."""
    hi_open: bool = False
    group: str = ""
    """The attribute of :class:`Resolved` this parameter sets ('' for MPC_TUNING)."""
    field: str = ""
    index: int | None = None
    """The entry of a pair field (0 front/depth, 1 rear/pitch), or None."""
    choices: tuple[str, ...] = ()
    """For a field of named choices: the names, the value being the index."""
    flag: bool = False
    """A true/false field, as 1/0."""
    advised: tuple[float, float, str] | None = None
    """(low, high, why): accepted outside these, with a warning."""

    def check(self, value: float) -> str | None:
        if not math.isfinite(value):
            return f"{self.name}: {value} is not a finite number"
        if self.kind == INT and value != round(value):
            return f"{self.name}: must be a whole number, got {value}"
        below = value <= self.lo if self.lo_open else value < self.lo
        above = value >= self.hi if self.hi_open else value > self.hi
        if below or above:
            left, right = "(" if self.lo_open else "[", ")" if self.hi_open else "]"
            return f"{self.name}: {value:g} outside {left}{self.lo:g}, {self.hi:g}{right}"
        return None

    def advice(self, value: float) -> str | None:
        """A warning for an accepted value outside the advised range, or None."""
        if self.advised is None:
            return None
        low, high, why = self.advised
        if low <= value <= high:
            return None
        side = f"below the advised {low:g}" if value < low else f"above the advised {high:g}"
        return f"{self.name} {value:g} is {side}: {why}"


def field_params(group: str, cls: type) -> list[ParamDef]:
    """The parameters declared by the fields of one config dataclass."""
    hints = typing.get_type_hints(cls)
    defs = []
    for f in dataclasses.fields(cls):
        names: tuple[str, ...] = f.metadata.get(PARAM, ())
        if not names:
            continue
        meta, tp = f.metadata, hints[f.name]
        choices = tuple(meta.get("choices", ()))
        is_pair = typing.get_origin(tp) is tuple
        if is_pair and len(names) != len(typing.get_args(tp)):
            raise TypeError(f"{cls.__name__}.{f.name}: one parameter name per entry")
        if choices:
            kind, lo, hi, lo_open, hi_open = INT, 0.0, float(len(choices) - 1), False, False
        elif tp is bool:
            kind, lo, hi, lo_open, hi_open = INT, 0.0, 1.0, False, False
        else:
            kind = INT if tp is int else FLOAT
            lo, lo_open = (meta["gt"], True) if "gt" in meta else (meta.get("ge", -math.inf), False)
            hi, hi_open = (meta["lt"], True) if "lt" in meta else (meta.get("le", math.inf), False)
        for index, name in enumerate(names):
            if len(name) > PARAM_NAME_MAX:
                raise TypeError(f"parameter name {name} is longer than {PARAM_NAME_MAX}")
            doc = str(meta.get(PARAM_DOC, ""))
            defs.append(
                ParamDef(
                    name,
                    kind,
                    float(lo),
                    float(hi),
                    doc,
                    lo_open=lo_open,
                    hi_open=hi_open,
                    group=group,
                    field=f.name,
                    index=index if is_pair else None,
                    choices=choices,
                    flag=tp is bool,
                    advised=meta.get(ADVISED),
                )
            )
    return defs


def _defs(config: VehicleConfig) -> tuple[ParamDef, ...]:
    names = tuple(config.controller.tunings)
    selector = ParamDef(TUNING_PARAM, INT, 0, len(names) - 1, "active tuning: " + ", ".join(names))
    defs = [selector]
    for group, cls in GROUPS:
        defs += field_params(group, cls)
    seen = [d.name for d in defs]
    if len(set(seen)) != len(seen):
        raise TypeError(f"a parameter name is declared twice: {seen}")
    return tuple(defs)


@dataclass(frozen=True)
class Resolved:
    """What a parameter set stands for."""

    tuning_name: str
    tuning: Tuning
    limits: Limits
    failsafe: FailsafeParams
    solver: SolverSettings


def mission_conflict(max_depth_m: float, deepest_m: float) -> str | None:
    """Why a maximum depth cannot stand beside a mission whose deepest set-point is
    ``deepest_m`` (an identification item's band counted), or None."""
    if max_depth_m < deepest_m:
        return f"{MAX_DEPTH_PARAM} below the mission's {deepest_m:g} m set-point"
    return None


def tuning_label(name: str | None, tuning: Tuning) -> str:
    """How the run log's ``tuning`` column names a controller: the tuning's name (``*`` when
    modified from the preset), Np, Nc and the weights."""
    values = f"Np={tuning.np} Nc={tuning.nc} r_w={tuning.r_w:g} r_o={tuning.r_o:g}"
    if tuning.formulation == "drag_aware":  # N_c is its number of blocks; it has no r_o
        values = f"drag-aware Np={tuning.np} blocks={tuning.nc} r_w={tuning.r_w:g}"
    elif tuning.formulation == "envelope":
        values = f"envelope {values}"
    elif tuning.dob_force_noise_n > 0.0:
        values += f" dob={tuning.dob_force_noise_n:g}"
    return f"{name} {values}" if name else values


class ParamTable:
    """The parameter definitions for one vehicle config, and the defaults it implies."""

    def __init__(self, config: VehicleConfig) -> None:
        self.config = config
        self.defs = _defs(config)
        self.by_name = {d.name: d for d in self.defs}
        self.tuning_names = tuple(config.controller.tunings)
        self._drag_aware = next(
            (t.drag_aware for t in config.controller.tunings.values() if t.drag_aware is not None),
            DRAG_AWARE_FALLBACK,
        )

    def _bases(self, tuning_index: int) -> dict[str, Any]:
        """The config's objects each group's parameters are laid over."""
        c = self.config
        tuning = c.controller.tunings[self.tuning_names[tuning_index]]
        return {
            "tuning": tuning,
            "drag_aware": tuning.drag_aware if tuning.drag_aware is not None else self._drag_aware,
            "solver": c.controller.solver,
            "limits": c.limits,
            "failsafe": c.failsafe,
        }

    def _values_of(self, group: str, obj: Any) -> dict[str, float]:
        values = {}
        for d in self.defs:
            if d.group != group:
                continue
            value = getattr(obj, d.field)
            if d.index is not None:
                value = value[d.index]
            values[d.name] = float(d.choices.index(value)) if d.choices else float(value)
        return values

    def defaults(self) -> dict[str, float]:
        index = self.tuning_names.index(self.config.controller.tuning)
        values = self.tuning_values(index)
        for group, base in self._bases(index).items():
            if group not in TUNING_GROUPS:
                values.update(self._values_of(group, base))
        return values

    def tuning_values(self, index: int) -> dict[str, float]:
        bases = self._bases(index)
        return {
            TUNING_PARAM: float(index),
            **self._values_of("tuning", bases["tuning"]),
            **self._values_of("drag_aware", bases["drag_aware"]),
        }

    def propose(
        self, values: dict[str, float], name: str, value: float
    ) -> tuple[dict[str, float], str | None]:
        """The parameter set after setting ``name`` to ``value``, or the reason it is refused."""
        definition = self.by_name.get(name)
        if definition is None:
            return values, f"unknown parameter {name}"
        reason = definition.check(value)
        if reason is not None:
            return values, reason
        updated = dict(values)
        if name == TUNING_PARAM:
            updated.update(self.tuning_values(round(value)))
        else:
            updated[name] = float(round(value)) if definition.kind == INT else float(value)
        _, reason = self.build(updated)
        return (updated, None) if reason is None else (values, reason)

    def build(self, values: dict[str, float]) -> tuple[Resolved | None, str | None]:
        """The tuning, limits and failsafe settings of a parameter set, or why it is invalid."""
        for definition in self.defs:
            if definition.name not in values:
                return None, f"{definition.name} missing"
            reason = definition.check(values[definition.name])
            if reason is not None:
                return None, reason
        index = round(values[TUNING_PARAM])
        parts = {
            group: self._assemble(group, base, values) for group, base in self._bases(index).items()
        }
        drag_aware = parts.pop("drag_aware")  # part of a tuning that has drag-aware settings
        if parts["tuning"].drag_aware is not None:
            parts["tuning"] = replace(parts["tuning"], drag_aware=drag_aware)
        for group, obj in parts.items():
            validate = getattr(obj, "validate", None)
            if validate is None:
                continue
            try:
                validate()
            except Invalid as exc:
                return None, self._reason(group, exc)
        try:
            self.config.check_tuning(parts["tuning"])
        except Invalid as exc:
            return None, self._reason("tuning", exc)
        try:
            self.config.check_settings(parts["limits"], parts["failsafe"])
        except Invalid as exc:
            group, _, key = exc.key.partition(".")
            return None, self._reason(group, Invalid(key, exc.reason))
        name = self.tuning_names[index]
        if parts["tuning"] != self.config.controller.tunings[name]:
            name = f"{name}*"  # modified from the preset
        return Resolved(name, **parts), None

    def _assemble(self, group: str, base: Any, values: dict[str, float]) -> Any:
        """``base`` with every field that has parameters set from ``values``."""
        changes: dict[str, Any] = {}
        entries: dict[str, list[float]] = {}
        for d in self.defs:
            if d.group != group:
                continue
            value = values[d.name]
            if d.choices:
                changes[d.field] = d.choices[round(value)]
            elif d.flag:
                changes[d.field] = bool(round(value))
            elif d.index is not None:
                entries.setdefault(d.field, []).append(float(value))
            else:
                changes[d.field] = round(value) if d.kind == INT else float(value)
        changes.update({name: tuple(pair) for name, pair in entries.items()})
        return replace(base, **changes)

    def _reason(self, group: str, exc: Invalid) -> str:
        """A rule's reason, named by the parameter of the key it names."""
        field, _, rest = exc.key.partition(".")
        index = int(rest) if rest.isdigit() else None
        for d in self.defs:
            if d.group == group and d.field == field and (index is None or d.index == index):
                return f"{d.name}: {exc.reason}"
        return exc.reason
