"""Scenario files: one TOML file describes one simulation (``liverfx run SCENARIO.toml``).

:meth:`Scenario.from_toml` reads and checks a file; every mistake raises :class:`ScenarioError` with a message
that names the file, the key path and the offending value, for example
``demos/x.toml: [loading] time_s must increase, got [0, 2, 1]``. Unknown sections and keys are errors too (a
misspelt key silently taking its default is the worst kind of wrong result). Units: mm, N, s; material
parameters in Pa as their names say. The parsed :class:`Scenario` is immutable; :meth:`Scenario.to_dict` gives
its resolved content (defaults filled in, presets expanded) as JSON-able data for ``summary.json``, and
``Scenario.from_dict(s.to_dict())`` gives ``s`` back.

The specs are plain data that check themselves: constructing a :class:`GeometrySpec`, :class:`ToolSpec`, ...
checks its values and raises the message a file would give (without the file's name), and a :class:`Scenario`
checks its sections against each other. Reading a file adds what only a file has: unknown keys, the types TOML
holds, the defaults, keys that do not apply to the kind of scenario, and the value as the file wrote it in a
message. No law is built: the material is checked with the laws' parameter declarations and their checks on
plain numbers (liverfx.materials), which the runner's laws share.

Coordinates (those of liverfx.geometry): a ``plane_slab`` has x in [-width/2, width/2] (the half slab [0,
width/2]) and y in [0, height], the fixed rear at y = 0 and the front at y = height, where the tool enters at
x = 0 moving in -y. An ``axisymmetric_block`` has x = r in [channel radius, radius] and y = z in [0, height], the
fixed base at z = 0 and the tool entering the top face on the axis.
Displacement values and forces are positive into the tissue.

Keys and defaults: ``docs/scenario.md``, generated from :mod:`liverfx.scenario_reference`, which the tests hold
to this reader (every key it accepts, and the defaults a file without the key gets).
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import re
import tomllib
import types
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from liverfx.fracture import channel_radius_for_energy_fraction_mm
from liverfx.materials import presets as _presets
from liverfx.materials.hyperelastic import DecoupledLawValues, ElasticLaw
from liverfx.materials.prony import checked_series
from liverfx.papers import (GOKGOL_TIP_ANGLE_DEG, GOKGOL_TOUGHNESS_J_M2, KOBAYASHI_COARSE_DIVISIONS, by_diameter,
                            OKAMURA_KARNOPP_BOVINE_LIVER)
from liverfx.scenario_reference import default as reference_default
from liverfx.solve.snes import LINE_SEARCH_TYPES

GEOMETRY_KINDS = ("axisymmetric_block", "plane_slab")
MODES_BY_KIND = {"axisymmetric_block": ("axisymmetric",), "plane_slab": ("plane_stress", "plane_strain")}
TOOL_KINDS = ("flat_punch", "smooth_punch", "round_probe", "needle")
#: The tools that touch the tissue through contact (a punch prescribes the top face's displacement instead).
CONTACT_TOOLS = ("round_probe", "needle")
CONTROLS = ("displacement", "force")
FORMULATIONS = ("displacement", "mixed")


SECTIONS = ("geometry", "material", "tool", "fracture", "loading", "output", "solver")
TOP_LEVEL_STRINGS = ("title", "description")


SLAB_ONLY_KEYS = ("width_mm", "thickness_mm", "structured", "coarse", "half")
BLOCK_ONLY_KEYS = ("radius_mm", "channel_radius_mm")
GEOMETRY_KEYS = ("kind", "mode", "height_mm", "mesh_size_mm", "refine_size_mm", "refine_depth_mm", "refine_band_mm",
                 "side_condition", *BLOCK_ONLY_KEYS, *SLAB_ONLY_KEYS, "inclusion_center_mm", "inclusion_semi_axes_mm")
REFINE_KEYS = ("refine_size_mm", "refine_depth_mm", "refine_band_mm")
SIDE_CONDITIONS = ("free", "roller")
TOOL_KEYS = ("kind", "radius_mm", "diameter_mm", "tip_angle_deg", "tip_radius_mm", "friction_coefficient",
             "shaft_friction")
#: [tool.shaft_friction]: Okamura's Karnopp parameters (liverfx.contact.KarnoppShaftFriction) and their sign.
SHAFT_FRICTION_SIGNS = {"C_p_N_mm": 1, "D_p_N_mm": 1, "b_p_Ns_mm2": 1, "C_n_N_mm": -1, "D_n_N_mm": -1,
                        "b_n_Ns_mm2": -1, "half_band_mm_s": 1}
SHAFT_FRICTION_PRESETS = {"okamura2004.bovine_liver": OKAMURA_KARNOPP_BOVINE_LIVER}
SHAFT_FRICTION_SOURCES = {"okamura2004.bovine_liver": "Okamura et al. 2004, Table I (bovine liver, the means), per mm of "
                                                      "contact length; the dead band dv/2 of section III-C"}
FRACTURE_KEYS = ("enabled", "toughness_J_m2", "model", "increment_mm", "release_substeps", "release_ratio_step",
                 "channel_energy_fraction", "precut_mm", "tip_cuts", "critical_opening_mm", "elastic_opening_fraction",
                 "contact_stiffness_ratio", "contact_smoothing_ratio")
#: how a crack path grows: released node by node (liverfx.fracture) or opened through a cohesive law
#: (liverfx.cohesive)
FRACTURE_MODELS = ("node_release", "cohesive")
#: the node-release crack's keys ([fracture] model = "node_release")
NODE_RELEASE_KEYS = ("increment_mm", "release_substeps", "release_ratio_step", "tip_cuts")
#: the cohesive crack's keys ([fracture] model = "cohesive")
COHESIVE_KEYS = ("critical_opening_mm", "elastic_opening_fraction", "contact_stiffness_ratio",
                 "contact_smoothing_ratio")
LOADING_KEYS = ("control", "time_s", "value", "steps", "max_step_s", "onset_mm")
OUTPUT_KEYS = ("dir", "track_points_mm")
SOLVER_KEYS = ("formulation", "degree", "quadrature_degree", "max_cutbacks", "fallback_line_search", "snes",
               "contact")
CONTACT_KEYS = ("penalty_scale", "augmentations", "penetration_tolerance_mm", "friction_slip_mm", "penalty_smoothing_mm",
                "push_held_tissue", "penalty_length_mm")
PRONY_KEYS = ("alpha", "tau_s")
SOFT_INCLUSION_KEYS = ("x_mm", "y_mm", "radius_mm", "stiffness_ratio", "transition_mm")
MATERIAL_KEYS = ("model", "preset", "viscous", "inclusion_stiffness_ratio", "prony", "soft_inclusion",
                 "options")  # + parameters

#: A message without a value (a missing key has none to show).
NOT_SHOWN = object()


class ScenarioError(ValueError):
    """A scenario file, dict or spec is invalid; the message names the source, the key path and the value.

    Its parts are kept too (``table``, ``key``, ``problem``, ``value``): a spec's own checks know no file, and
    reading one names it and shows the value as the file wrote it (:meth:`_Section.reporting`)."""

    def __init__(self, message: str, *, source: str | None = None, table: str | None = None,
                 key: str | None = None, problem: str = "", value=NOT_SHOWN):
        super().__init__(message)
        self.source, self.table, self.key, self.problem, self.value = source, table, key, problem, value

    @classmethod
    def at(cls, table: str, key: str | None, problem: str, value=NOT_SHOWN, source: str | None = None):
        """``source: [table] key problem, got value``."""
        where = f"[{table}]" + (f" {key}" if key else "")
        got = "" if value is NOT_SHOWN else f", got {_show(value)}"
        return cls(f"{source + ': ' if source else ''}{where} {problem}{got}", source=source, table=table, key=key,
                   problem=problem, value=value)

    def with_source(self, source: str, key: str | None = None, value=NOT_SHOWN) -> "ScenarioError":
        """The same error from ``source`` (with ``key`` and ``value`` as the file wrote them, if given); one that
        names its source already is returned as it is."""
        if self.source is not None or self.table is None:
            return self
        shown = self.value if value is NOT_SHOWN or self.value is NOT_SHOWN else value
        return ScenarioError.at(self.table, key or self.key, self.problem, shown, source=source)


@contextmanager
def _from_source(source: str):
    """Errors of the checks run inside name ``source``."""
    try:
        yield
    except ScenarioError as error:
        raise error.with_source(source) from None


def _plain(value):
    """TOML-like plain data (lists, dicts) from the specs' tuples and read-only mappings."""
    if isinstance(value, (types.MappingProxyType, dict)):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def _show(value) -> str:
    return repr(_plain(value))


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _suggest(key: str, known) -> str:
    """' (did you mean X?)' for a near miss: a misspelling, or a known key missing its unit suffix."""
    known = list(known)
    close = difflib.get_close_matches(key, known, n=1)
    if not close:
        close = [k for k in known if len(key) >= 3 and (k.startswith(key) or key.startswith(k))][:1]
    return f" (did you mean {close[0]}?)" if close else ""


def _kind_only(kind: str) -> str:
    return f"applies to kind = {kind!r} only"


def _needles_only(kind: str, where: str = "") -> str:
    return f"applies to needles only, not {where}kind = {kind!r}"


#: [fracture] channel_energy_fraction chooses the axis channel's radius r0: there is none elsewhere.
CHANNEL_FRACTION_APPLIES = "applies to a crack in an axisymmetric_block (the axis channel's radius)"


class _Table:
    """The value checks of one table, which each spec's ``__post_init__`` runs on its fields (and reading on what a
    file holds): each failure raises :class:`ScenarioError` naming the key and the value."""

    def __init__(self, name: str):
        self.name = name

    def error(self, key: str | None, problem: str, value=NOT_SHOWN) -> ScenarioError:
        return ScenarioError.at(self.name, key, problem, value)

    def check_given(self, key: str, value) -> None:
        if value is None:
            raise self.error(key, "is required")

    def check_number(self, key: str, value, *, low: float | None = None, high: float | None = None,
                     low_open: bool = False, high_open: bool = False) -> None:
        if not _is_number(value) or not math.isfinite(value):
            raise self.error(key, "must be a finite number", value)
        if low is not None and (value < low or (low_open and value == low)):
            raise self.error(key, f"must be {'>' if low_open else '>='} {low:g}", value)
        if high is not None and (value > high or (high_open and value == high)):
            raise self.error(key, f"must be {'<' if high_open else '<='} {high:g}", value)

    def check_integer(self, key: str, value, *, low: int | None = None) -> None:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(key, "must be an integer", value)
        if low is not None and value < low:
            raise self.error(key, f"must be >= {low}", value)

    def check_string(self, key: str, value, choices: tuple[str, ...] | None = None) -> None:
        if not isinstance(value, str):
            raise self.error(key, "must be a string", value)
        if choices is not None and value not in choices:
            raise self.error(key, f"must be one of {', '.join(choices)}", value)

    def check_boolean(self, key: str, value) -> None:
        if not isinstance(value, bool):
            raise self.error(key, "must be true or false", value)

    def check_numbers(self, key: str, value, *, length: int | None = None, min_length: int = 0) -> None:
        if not isinstance(value, (list, tuple)) or not all(_is_number(v) and math.isfinite(v) for v in value):
            raise self.error(key, "must be a list of finite numbers", value)
        if length is not None and len(value) != length:
            raise self.error(key, f"must have {length} values", value)
        if len(value) < min_length:
            raise self.error(key, f"must have at least {min_length} values", value)


class _Section(_Table):
    """One TOML table of a file: every reader consumes its key (checking the type TOML holds and filling in the
    default) and ``finish`` rejects the rest; the specs check the values."""

    def __init__(self, source: str, name: str, data, known: tuple[str, ...] | None = None,
                 synonyms: Mapping[str, str] | None = None):
        super().__init__(name)
        self.source = source
        if not isinstance(data, Mapping):
            raise ScenarioError(f"{source}: [{name}] must be a table, got {_show(data)}")
        self.data = dict(data)
        self.used: set[str] = set()
        self.known = known
        #: spec field -> the key a file may give it by instead (the tool's radius_mm as diameter_mm)
        self.synonyms = dict(synonyms or {})
        if known is not None:  # before any "is required": a misspelt key is the likelier mistake
            for key in self.data:
                if key not in known:
                    self._unknown(key, known)

    def _unknown(self, key: str, known) -> None:
        raise self.error(key, f"is not a known key{_suggest(key, known)}; known keys: {', '.join(known)}",
                         self.data[key])

    def error(self, key: str | None, problem: str, value=NOT_SHOWN) -> ScenarioError:
        return ScenarioError.at(self.name, key, problem, value, source=self.source)

    @contextmanager
    def reporting(self):
        """Errors of the specs built (and checked) inside: named with the file, and about a key of this table with
        the key and value as the file wrote them."""
        try:
            yield
        except ScenarioError as error:
            written = self._as_written(error.key) if error.table == self.name and error.key else None
            raise (error.with_source(self.source, *written) if written else error.with_source(self.source)) from None

    def _as_written(self, key: str):
        """(key, value) as the file wrote the spec field ``key`` (``name[i]``: the i-th item), or None."""
        match = re.fullmatch(r"(\w+)\[(\d+)\]", key)
        name, index = (match[1], int(match[2])) if match else (key, None)
        name = name if name in self.data else self.synonyms.get(name)
        if name not in self.data:
            return None
        value = self.data[name]
        if index is None:
            return name, value
        if isinstance(value, (list, tuple)) and index < len(value):
            return f"{name}[{index}]", value[index]
        return None

    def has(self, key: str) -> bool:
        return key in self.data

    def raw(self, key: str, default=None):
        self.used.add(key)
        return self.data.get(key, default)

    def _take(self, key: str, required: bool = False, hint: str = ""):
        """(present, value) of ``key``; a missing required key raises."""
        self.used.add(key)
        if key in self.data:
            return True, self.data[key]
        if required:
            raise self.error(key, f"is required{hint}", NOT_SHOWN)
        return False, None

    def number(self, key: str, default=None) -> float | None:
        present, value = self._take(key)
        if not present:
            return default
        self.check_number(key, value)
        return float(value)

    def integer(self, key: str, default=None) -> int | None:
        present, value = self._take(key)
        if not present:
            return default
        self.check_integer(key, value)
        return value

    def string(self, key: str, default=None, *, choices: tuple[str, ...] | None = None,
               required: bool = False) -> str | None:
        present, value = self._take(key, required, f" (one of {', '.join(choices)})" if choices else "")
        if not present:
            return default
        self.check_string(key, value, choices)
        return value

    def boolean(self, key: str, default: bool) -> bool:
        present, value = self._take(key)
        if not present:
            return default
        self.check_boolean(key, value)
        return value

    def number_list(self, key: str) -> tuple[float, ...] | None:
        present, value = self._take(key)
        if not present:
            return None
        self.check_numbers(key, value)
        return tuple(float(v) for v in value)

    def table(self, key: str) -> Mapping | None:
        present, value = self._take(key)
        if not present:
            return None
        if not isinstance(value, Mapping):
            raise ScenarioError(f"{self.source}: [{self.name}.{key}] must be a table, got {_show(value)}")
        return value

    def forbid(self, key: str, reason: str) -> None:
        if key in self.data:
            raise self.error(key, reason, self.data[key])

    def finish(self, known: tuple[str, ...] | None = None) -> None:
        unknown = [key for key in self.data if key not in self.used]
        if unknown:
            self._unknown(unknown[0], known or self.known or tuple(sorted(self.used)))


# --- how a spec's fields are written (Scenario.to_dict): each under its own name, unless its metadata says ------

def _stated_when(condition: Callable[[Any, "Scenario"], bool]) -> dict:
    """Field metadata: a file states the key only when ``condition(spec, scenario)`` holds; otherwise the reader
    refuses it (it does not apply to this kind of scenario) or derives it."""
    return {"stated_when": condition}


def _written_as(write: Callable[[Any], Mapping]) -> dict:
    """Field metadata: the file's keys for the field are those of ``write(spec)``."""
    return {"written_as": write}


#: Field metadata of a mapping whose items are keys of the spec's own table (the material's parameters).
_INLINE = {"inline": True}


def _table(spec, scenario: "Scenario") -> dict:
    """A spec as its table in a file: every field under its own name (a nested spec as a sub-table), but None (a key
    left out: its default) and what the field's metadata says; fields that do not compare (the source) are no
    content."""
    table: dict[str, Any] = {}
    for f in dataclasses.fields(spec):
        value = getattr(spec, f.name)
        if not f.compare or value is None or not f.metadata.get("stated_when", lambda *_: True)(spec, scenario):
            continue
        if "written_as" in f.metadata:
            table.update(f.metadata["written_as"](spec))
        elif f.metadata.get("inline"):
            table.update(value)
        elif dataclasses.is_dataclass(value):
            table[f.name] = _table(value, scenario)
        else:
            table[f.name] = value
    return _plain(table)


# --- the specs: each checks its own values when constructed ------------------------------------------------------

def _is_block(geometry, _scenario=None) -> bool:
    return geometry.kind == "axisymmetric_block"


def _is_slab(geometry, _scenario=None) -> bool:
    return geometry.kind == "plane_slab"


def _channel_is_stated(geometry, scenario) -> bool:
    """A block's channel radius, unless [fracture] channel_energy_fraction derives it."""
    fracture = scenario.fracture
    return _is_block(geometry) and (fracture is None or fracture.channel_energy_fraction is None)


@dataclass(frozen=True)
class GeometrySpec:
    kind: str
    mode: str
    height_mm: float
    mesh_size_mm: float = field(metadata=_stated_when(lambda g, _: not g.coarse))  # coarse: width / 10
    refine_size_mm: float | None          # None on the structured grids (coarse, structured)
    radius_mm: float | None = None
    width_mm: float | None = None
    thickness_mm: float | None = None
    structured: bool = field(default=reference_default("geometry", "structured"), metadata=_stated_when(_is_slab))
    coarse: bool = field(default=reference_default("geometry", "coarse"), metadata=_stated_when(_is_slab))
    half: bool = field(default=reference_default("geometry", "half"), metadata=_stated_when(_is_slab))
    refine_depth_mm: float | None = None
    refine_band_mm: float | None = None
    channel_radius_mm: float = field(default=reference_default("geometry", "channel_radius_mm"),
                                     metadata=_stated_when(_channel_is_stated))
    inclusion_center_mm: tuple[float, float] | None = None
    inclusion_semi_axes_mm: tuple[float, float] | None = None
    side_condition: str = reference_default("geometry", "side_condition")

    def __post_init__(self):
        check = _Table("geometry")
        check.check_string("kind", self.kind, GEOMETRY_KINDS)
        modes = MODES_BY_KIND[self.kind]
        if self.mode not in modes:
            raise check.error("mode", f"must be {' or '.join(modes)} for kind = {self.kind!r}", self.mode)
        height = self.height_mm
        check.check_given("height_mm", height)
        check.check_number("height_mm", height, low=0.0, low_open=True)
        block = _is_block(self)
        for key in SLAB_ONLY_KEYS if block else BLOCK_ONLY_KEYS:
            if getattr(self, key) != _default(GeometrySpec, key):
                raise check.error(key, _kind_only("plane_slab" if block else "axisymmetric_block"), getattr(self, key))
        if block:
            radius, channel = self.radius_mm, self.channel_radius_mm
            check.check_given("radius_mm", radius)
            check.check_number("radius_mm", radius, low=0.0, low_open=True)
            check.check_number("channel_radius_mm", channel, low=0.0)
            if channel >= radius:
                raise check.error("channel_radius_mm", f"must be smaller than radius_mm = {radius:g}", channel)
            smallest = min(radius, height)
        else:
            width, channel = self.width_mm, 0.0
            for key in ("width_mm", "thickness_mm"):
                check.check_given(key, getattr(self, key))
                check.check_number(key, getattr(self, key), low=0.0, low_open=True)
            smallest = min(width, height)
        check.check_string("side_condition", self.side_condition, SIDE_CONDITIONS)
        self._check_mesh(check, smallest)
        self._check_inclusion(check, channel)

    def _check_mesh(self, check: _Table, smallest_side_mm: float) -> None:
        height = self.height_mm
        for key in ("structured", "coarse", "half"):
            check.check_boolean(key, getattr(self, key))
        if self.coarse and self.structured:
            raise check.error("structured", "and coarse = true are both given: coarse is the structured 10 x 10 grid",
                              True)
        mesh_size = self.mesh_size_mm
        if self.coarse and mesh_size != self.width_mm / KOBAYASHI_COARSE_DIVISIONS:
            raise check.error("mesh_size_mm", COARSE_MESH_SIZE, mesh_size)
        check.check_number("mesh_size_mm", mesh_size, low=0.0, low_open=True)
        if mesh_size > 0.5 * smallest_side_mm:
            raise check.error("mesh_size_mm", f"must be at most half the smallest side ({0.5 * smallest_side_mm:g} "
                              "mm)", mesh_size)
        if self.structured:
            for key, length in (("width_mm", self.width_mm), ("height_mm", height)):
                cells = length / mesh_size
                if abs(cells - round(cells)) > 1e-6:
                    raise check.error("mesh_size_mm", f"must divide {key} = {length:g} into whole squares when "
                                      "structured = true", mesh_size)
            if round(self.width_mm / mesh_size) % 2:
                raise check.error("mesh_size_mm", f"must give an even number of columns across width_mm = "
                                  f"{self.width_mm:g} when structured = true (a node at x = 0)", mesh_size)
        if self.coarse or self.structured:
            for key in REFINE_KEYS:
                if getattr(self, key) is not None:
                    raise check.error(key, _off_the_grid(self.coarse), getattr(self, key))
        else:
            check.check_given("refine_size_mm", self.refine_size_mm)
            check.check_number("refine_size_mm", self.refine_size_mm, low=0.0, low_open=True, high=mesh_size)
            if self.refine_depth_mm is not None:
                check.check_number("refine_depth_mm", self.refine_depth_mm, low=0.0, low_open=True, high=height)
            if self.refine_band_mm is not None:
                check.check_number("refine_band_mm", self.refine_band_mm, low=0.0, low_open=True)

    def _check_inclusion(self, check: _Table, channel: float) -> None:
        center, semi_axes = self.inclusion_center_mm, self.inclusion_semi_axes_mm
        if (center is None) != (semi_axes is None):
            given, missing = (("inclusion_center_mm", "inclusion_semi_axes_mm") if semi_axes is None
                              else ("inclusion_semi_axes_mm", "inclusion_center_mm"))
            raise check.error(given, f"needs {missing} too", list(center if semi_axes is None else semi_axes))
        if center is None:
            return
        check.check_numbers("inclusion_center_mm", center, length=2)
        check.check_numbers("inclusion_semi_axes_mm", semi_axes, length=2)
        if min(semi_axes) <= 0.0:
            raise check.error("inclusion_semi_axes_mm", "must be positive", list(semi_axes))
        (cx, cy), (a, b) = center, semi_axes
        height = self.height_mm
        if _is_block(self):
            inside, body = 0.0 <= cx and cx + a < self.radius_mm, f"the block r in [0, {self.radius_mm:g}]"
        else:
            half_width = 0.5 * self.width_mm
            inside, body = abs(cx) + a < half_width, f"the slab x in [{-half_width:g}, {half_width:g}]"
        if not inside or cy - b <= 0.0 or cy + b >= height:
            raise check.error("inclusion_center_mm", f"with semi-axes {list(semi_axes)} puts the inclusion outside "
                              f"{body}, y in [0, {height:g}]", list(center))
        if not _is_block(self):
            return
        if cx != 0.0 and cx - a <= channel:
            raise check.error("inclusion_center_mm", f"with semi-axes {list(semi_axes)} must be centred on the "
                              f"axis (x = 0: a spheroid) or lie in x - a > channel_radius_mm = {channel:g} (a ring)",
                              list(center))
        if cx == 0.0 and a <= channel:
            raise check.error("inclusion_semi_axes_mm", f"puts the spheroid inside the channel (channel_radius_mm "
                              f"= {channel:g})", list(semi_axes))
        path_bottom = height - (self.refine_depth_mm if self.refine_depth_mm is not None else height)
        if cx == 0.0 and self.refine_size_mm is not None and cy + b > path_bottom:
            raise check.error("inclusion_center_mm", f"with semi-axes {list(semi_axes)} reaches the refined needle "
                              f"path (y > {path_bottom:g} mm): set refine_depth_mm above the inclusion", list(center))

    @property
    def axisymmetric(self) -> bool:
        return self.mode == "axisymmetric"

    @property
    def has_inclusion(self) -> bool:
        return self.inclusion_center_mm is not None

    @property
    def x_range_mm(self) -> tuple[float, float]:
        """Extent of the reference domain in x (r for the axisymmetric block)."""
        if self.kind == "axisymmetric_block":
            return self.channel_radius_mm, self.radius_mm
        return (0.0 if self.half else -0.5 * self.width_mm), 0.5 * self.width_mm

    @property
    def lateral_half_size_mm(self) -> float:
        """Distance from the tool axis to the side: the block radius or half the slab width."""
        return self.radius_mm if self.kind == "axisymmetric_block" else 0.5 * self.width_mm

    def contains(self, point_mm, tolerance_mm: float = 1e-9) -> bool:
        x, y = point_mm
        lo, hi = self.x_range_mm
        return lo - tolerance_mm <= x <= hi + tolerance_mm and -tolerance_mm <= y <= self.height_mm + tolerance_mm


COARSE_MESH_SIZE = "is fixed by coarse = true (Kobayashi's 10 x 10 squares): leave it out"


def _off_the_grid(coarse: bool) -> str:
    return f"does not apply to the regular grid of {'coarse' if coarse else 'structured'} = true"


def _default(spec_class, name: str):
    """The default of a spec's field."""
    f = spec_class.__dataclass_fields__[name]
    return f.default_factory() if f.default_factory is not dataclasses.MISSING else f.default


def _preset_and_viscous(material) -> dict:
    """A preset with its switch: reading the preset back restores its Prony series unless viscous = false."""
    return {"preset": material.preset, "viscous": material.viscous}


def _has_inclusion(_spec, scenario) -> bool:
    return scenario.geometry.has_inclusion


#: A vessel's stiffness over the tissue's: Kobayashi 2009's vena cava, "approximately 0 Pa" (the meshed inclusion's
#: default, and the stiffness the discrepancy workflow's soft_inclusion holds while it fits position and size).
VESSEL_STIFFNESS_RATIO = reference_default("material", "inclusion_stiffness_ratio")

#: The soft inclusion's edge width when none is given, as a fraction of [geometry] mesh_size_mm: the edge spread
#: over about an element, which the mesh can represent (and independent of the radius, which may be fitted).
SOFT_INCLUSION_TRANSITION_FRACTION = 0.5


@dataclass(frozen=True)
class SoftInclusionSpec:
    """[material.soft_inclusion]: a disc (a sphere on the block's axis, a ring off it, a cylinder in the slab) whose
    stiffness is ``stiffness_ratio`` times the tissue's, through a smooth indicator on the fixed mesh
    (:mod:`liverfx.materials.inclusion`)."""

    y_mm: float
    radius_mm: float
    stiffness_ratio: float
    x_mm: float = reference_default("material.soft_inclusion", "x_mm")
    #: None: SOFT_INCLUSION_TRANSITION_FRACTION x [geometry] mesh_size_mm
    transition_mm: float | None = None

    def __post_init__(self):
        check = _Table("material.soft_inclusion")
        for key in ("x_mm", "y_mm"):
            check.check_number(key, getattr(self, key))
        for key in ("radius_mm", "stiffness_ratio"):
            check.check_number(key, getattr(self, key), low=0.0, low_open=True)
        if self.transition_mm is not None:
            check.check_number("transition_mm", self.transition_mm, low=0.0, low_open=True)

    def law_values(self, geometry: "GeometrySpec") -> dict[str, float]:
        """The five values of :class:`~liverfx.materials.inclusion.SoftInclusion` in ``geometry``."""
        edge = (self.transition_mm if self.transition_mm is not None
                else SOFT_INCLUSION_TRANSITION_FRACTION * geometry.mesh_size_mm)
        return {"x_mm": self.x_mm, "y_mm": self.y_mm, "radius_mm": self.radius_mm,
                "stiffness_ratio": self.stiffness_ratio, "transition_mm": edge}


@dataclass(frozen=True)
class MaterialSpec:
    model: str
    parameters: Mapping[str, float] = field(metadata=_INLINE)
    prony: Mapping[str, tuple[float, ...]] | None = None
    preset: str | None = field(default=None, metadata=_written_as(_preset_and_viscous))
    options: Mapping[str, Any] = field(default_factory=lambda: types.MappingProxyType({}),
                                       metadata=_stated_when(lambda m, _: bool(m.options)))
    inclusion_stiffness_ratio: float = field(default=VESSEL_STIFFNESS_RATIO, metadata=_stated_when(_has_inclusion))
    soft_inclusion: SoftInclusionSpec | None = None

    def __post_init__(self):
        check = _Table("material")
        check.check_string("model", self.model, tuple(_presets.MODELS))
        if self.preset is not None:
            _check_preset(check, self.preset)
        check.check_number("inclusion_stiffness_ratio", self.inclusion_stiffness_ratio, low=0.0, low_open=True,
                           high=1.0)
        law_class = _presets.MODELS[self.model]
        if self.prony is not None:
            self._check_prony(law_class)
        self._check_options(law_class)
        self._check_parameters(check, law_class)
        self._check_law(law_class)

    def _check_prony(self, law_class) -> None:
        series = _Table("material.prony")
        alpha, tau_s = self.prony.get("alpha"), self.prony.get("tau_s")
        series.check_numbers("alpha", alpha, min_length=1)
        series.check_numbers("tau_s", tau_s, min_length=1)
        if len(alpha) != len(tau_s):
            raise series.error("tau_s", f"must have as many values as alpha ({len(alpha)})", list(tau_s))
        if not issubclass(law_class, ElasticLaw):
            raise series.error(None, f"applies to the elastic laws, not model = {self.model!r}", self.prony)

    def _check_options(self, law_class) -> None:
        options = _Table("material.options")
        allowed = law_class.option_names()
        for key, value in self.options.items():
            if key not in allowed:
                raise options.error(key, f"is not an option of model {self.model!r} (options: "
                                    f"{', '.join(sorted(allowed)) or 'none'})", value)
            if not isinstance(value, (str, int, float, bool)):
                raise options.error(key, "must be a string, number or boolean", value)

    def _check_parameters(self, check: _Table, law_class) -> None:
        """Each parameter against the law's declaration: known, a number, given (or defaulted), in its range."""
        declared = {p.name: p for p in law_class.parameters}
        for key, value in self.parameters.items():
            if key not in declared:
                hint = _suggest(key, list(declared) + list(MATERIAL_KEYS))
                raise check.error(key, f"is not a parameter of model {self.model!r}{hint}; its parameters: "
                                  f"{', '.join(declared)}", value)
            if not _is_number(value):
                raise check.error(key, "must be a number", value)
        for name, parameter in declared.items():
            if name not in self.parameters:
                raise check.error(name, f"is required by model {self.model!r} ({parameter.description})")
            try:
                parameter.check(self.model, self.parameters[name])
            except (TypeError, ValueError):
                lo = "[" if parameter.low_inclusive else "("
                hi = "]" if parameter.high_inclusive else ")"
                raise check.error(name, f"must lie in {lo}{parameter.low:g}, {parameter.high:g}{hi} "
                                  f"({parameter.description})", self.parameters[name]) from None

    def _check_law(self, law_class) -> None:
        """The law's own checks on these numbers (MooneyRivlin5's C10 + C01 > 0, Prony's sum(alpha) < 1, the
        options' values), with the law's message under the table and key it is about."""
        try:
            law_class.check_options(**self.options)
            law_class.check_values(self.parameters)
            if self.prony is not None:
                checked_series(self.prony["alpha"], self.prony["tau_s"])
        except (TypeError, ValueError) as error:
            message = str(error)
            option = next((key for key in self.options if f" {key} " in f" {message} "), None)
            if message.startswith("prony: "):
                raise ScenarioError.at("material.prony", None, message[len("prony: "):], self.prony) from None
            if option is not None:
                raise ScenarioError.at("material.options", option, message, self.options[option]) from None
            raise ScenarioError.at("material", None, message, self.parameters) from None

    @property
    def viscous(self) -> bool:
        return self.prony is not None

    @property
    def has_isochoric_split(self) -> bool:
        """Whether the law's energy is an isochoric part plus a volumetric one (the mixed formulation needs it); a
        Prony series' stress is no energy's derivative."""
        return not self.viscous and _presets.MODELS[self.model].has_isochoric_split

    def build(self, **options):
        """The liverfx law (with its Prony series, if any; the soft inclusion is the driver's, since it needs the
        geometry); ``options`` add to or override [material.options]."""
        prony = None if self.prony is None else {k: list(v) for k, v in self.prony.items()}
        return _presets.make_material(self.model, dict(self.parameters), prony, **{**self.options, **options})

    def scaled(self, factor: float) -> "MaterialSpec":
        """The same law with every stiffness (every ``*_Pa`` parameter) times ``factor``."""
        parameters = {k: (v * factor if k.endswith("_Pa") else v) for k, v in self.parameters.items()}
        return replace(self, parameters=types.MappingProxyType(parameters), preset=None)

    def inclusion(self) -> "MaterialSpec":
        """The inclusion's material: this law scaled by ``inclusion_stiffness_ratio``."""
        return self.scaled(self.inclusion_stiffness_ratio)

    def build_inclusion(self, **options):
        return self.inclusion().build(**options)


def _check_preset(check: _Table, preset) -> None:
    check.check_string("preset", preset)
    if preset not in _presets.PRESETS:
        raise check.error("preset", f"is not a known preset{_suggest(preset, _presets.PRESETS)}; known presets: "
                          f"{', '.join(_presets.PRESETS)}", preset)


def _check_radius(check: _Table, radius_mm) -> None:
    check.check_number("radius_mm", radius_mm, low=0.0, low_open=True)


def _radius_as_written(tool) -> dict:
    """Needles and probes are sized by their diameter (Gokgol's tables), punches by their radius."""
    if tool.kind in CONTACT_TOOLS:
        return {"diameter_mm": tool.diameter_mm}
    return {"radius_mm": tool.radius_mm}


def _shaft_friction_table(tool) -> dict:
    """[tool.shaft_friction]: its preset (if any) and the values it resolves to."""
    preset = {"preset": tool.shaft_friction_preset} if tool.shaft_friction_preset else {}
    return {"shaft_friction": preset | dict(tool.shaft_friction)}


def _is_needle(tool, _scenario=None) -> bool:
    return tool.kind == "needle"


@dataclass(frozen=True)
class ToolSpec:
    kind: str
    radius_mm: float = field(metadata=_written_as(_radius_as_written))
    tip_angle_deg: float | None = None
    friction_coefficient: float = reference_default("tool", "friction_coefficient")
    tip_radius_mm: float = field(default=reference_default("tool", "tip_radius_mm"), metadata=_stated_when(_is_needle))
    #: Okamura's Karnopp shaft friction: the keys of SHAFT_FRICTION_SIGNS -> value, or None (off)
    shaft_friction: Mapping[str, float] | None = field(default=None, metadata=_written_as(_shaft_friction_table))
    #: written in [tool.shaft_friction] as its preset key
    shaft_friction_preset: str | None = field(default=None, metadata=_stated_when(lambda *_: False))

    def __post_init__(self):
        check = _Table("tool")
        check.check_string("kind", self.kind, TOOL_KINDS)
        radius = self.radius_mm
        _check_radius(check, radius)
        if _is_needle(self):
            if self.tip_angle_deg is None:
                raise check.error("tip_angle_deg", f"is required for a needle of diameter {2 * radius:g} mm "
                                  "(Gokgol's angles are for 2, 3, 4 and 5 mm)")
            check.check_number("tip_angle_deg", self.tip_angle_deg, low=0.0, high=180.0, low_open=True,
                               high_open=True)
            check.check_number("tip_radius_mm", self.tip_radius_mm, low=0.0, high=radius, high_open=True)
        else:
            for key in ("tip_angle_deg", "tip_radius_mm"):
                if getattr(self, key) != _default(ToolSpec, key):
                    raise check.error(key, _needles_only(self.kind), getattr(self, key))
        friction = self.friction_coefficient
        check.check_number("friction_coefficient", friction, low=0.0)
        if self.kind in ("flat_punch", "smooth_punch") and friction != 0.0:
            reason = "is bonded to the tissue" if self.kind == "flat_punch" else "lets the tissue slide freely"
            raise check.error("friction_coefficient", f"must be 0: the {self.kind} {reason} (no contact)", friction)
        if self.shaft_friction is not None:
            self._check_shaft_friction(check)

    def _check_shaft_friction(self, check: _Table) -> None:
        shaft = _Table("tool.shaft_friction")
        if not _is_needle(self):
            raise shaft.error(None, _needles_only(self.kind, "[tool] "), _shaft_friction_table(self)["shaft_friction"])
        if self.friction_coefficient != 0.0:
            raise check.error("friction_coefficient", "must be 0 with [tool.shaft_friction]: Okamura's shaft friction "
                              "replaces Coulomb friction on the crack faces (both would count it twice)",
                              self.friction_coefficient)
        if self.shaft_friction_preset is not None:
            shaft.check_string("preset", self.shaft_friction_preset, tuple(SHAFT_FRICTION_PRESETS))
        for key, sign in SHAFT_FRICTION_SIGNS.items():
            value = self.shaft_friction.get(key)
            if value is None:
                raise shaft.error(key, "is required without a preset (or give preset = "
                                  f"{', '.join(map(repr, SHAFT_FRICTION_PRESETS))})")
            if key == "half_band_mm_s":
                shaft.check_number(key, value, low=0.0, low_open=True)
            elif sign > 0:
                shaft.check_number(key, value, low=0.0)
            else:
                shaft.check_number(key, value, high=0.0)

    @property
    def diameter_mm(self) -> float:
        return 2.0 * self.radius_mm


def _when_enabled(fracture, _scenario=None) -> bool:
    """The keys of the crack's growth: a file without a crack has none."""
    return fracture.enabled


def _when_node_release(fracture, _scenario=None) -> bool:
    return fracture.enabled and fracture.model == "node_release"


def _when_cohesive(fracture, _scenario=None) -> bool:
    return fracture.enabled and fracture.model == "cohesive"


def _contact_when_penalty_is_stated(_contact, scenario) -> bool:
    """The penalty's own keys, the augmented contact's and the held line's: with a cohesive crack the penalty
    follows the cohesive law."""
    return not (scenario.fracture is not None and _when_cohesive(scenario.fracture))


@dataclass(frozen=True)
class FractureSpec:
    enabled: bool = reference_default("fracture", "enabled")
    toughness_J_m2: float | None = None
    #: FRACTURE_MODELS: node release or a cohesive law
    model: str = field(default=reference_default("fracture", "model"), metadata=_stated_when(_when_enabled))
    #: crack advance per release decision (a physical length: mesh-independent)
    increment_mm: float = field(default=reference_default("fracture", "increment_mm"),
                               metadata=_stated_when(_when_node_release))
    #: substeps of a release path (ContactInsertion's release_substeps)
    release_substeps: int = field(default=reference_default("fracture", "release_substeps"),
                                 metadata=_stated_when(_when_node_release))
    #: largest growth of the release ratio per substep before the first rupture
    release_ratio_step: float = field(default=reference_default("fracture", "release_ratio_step"),
                                     metadata=_stated_when(_when_node_release))
    #: the axis channel's radius r0 chosen so that opening it to the needle stores this share of J pi d per mm;
    #: [geometry] channel_radius_mm then holds the r0 it gives (fracture.channel_radius_for_energy_fraction_mm)
    channel_energy_fraction: float | None = None
    #: the crack's length at the start: the path is cut this far in from the surface (a path cut before, such as
    #: a first insertion's), and only the rest costs the toughness
    precut_mm: float = field(default=reference_default("fracture", "precut_mm"),
                            metadata=_stated_when(_when_enabled))
    #: the tip cuts the held front when its push along the path reaches J x the crack area per mm
    tip_cuts: bool = field(default=reference_default("fracture", "tip_cuts"),
                           metadata=_stated_when(_when_node_release))
    #: the cohesive face's normal opening at which it is cut (mm)
    critical_opening_mm: float = field(default=reference_default("fracture", "critical_opening_mm"),
                                       metadata=_stated_when(_when_cohesive))
    #: the cohesive traction's peak at this share of critical_opening_mm
    elastic_opening_fraction: float = field(default=reference_default("fracture", "elastic_opening_fraction"),
                                            metadata=_stated_when(_when_cohesive))
    #: the contact penalty over the cohesive law's initial stiffness
    contact_stiffness_ratio: float = field(default=reference_default("fracture", "contact_stiffness_ratio"),
                                           metadata=_stated_when(_when_cohesive))
    #: the contact pressure's smoothing length over its penetration at the cohesive strength
    contact_smoothing_ratio: float = field(default=reference_default("fracture", "contact_smoothing_ratio"),
                                              metadata=_stated_when(_when_cohesive))

    def __post_init__(self):
        check = _Table("fracture")
        check.check_boolean("enabled", self.enabled)
        if self.toughness_J_m2 is not None:
            check.check_number("toughness_J_m2", self.toughness_J_m2, low=0.0, low_open=True)
            if not self.enabled:
                raise check.error("toughness_J_m2", "has no effect with enabled = false", self.toughness_J_m2)
        check.check_number("increment_mm", self.increment_mm, low=0.0, low_open=True)
        check.check_integer("release_substeps", self.release_substeps, low=1)
        check.check_number("release_ratio_step", self.release_ratio_step, low=0.0, low_open=True)
        check.check_number("precut_mm", self.precut_mm, low=0.0)
        check.check_boolean("tip_cuts", self.tip_cuts)
        check.check_string("model", self.model, FRACTURE_MODELS)
        check.check_number("critical_opening_mm", self.critical_opening_mm, low=0.0, low_open=True)
        check.check_number("elastic_opening_fraction", self.elastic_opening_fraction, low=0.0, high=1.0,
                           low_open=True, high_open=True)
        check.check_number("contact_stiffness_ratio", self.contact_stiffness_ratio, low=0.0, low_open=True)
        check.check_number("contact_smoothing_ratio", self.contact_smoothing_ratio, low=0.0)
        if self.model == "cohesive" and self.tip_cuts:
            raise check.error("tip_cuts", "cuts a node-release path: it has no effect with model = \"cohesive\"",
                              True)
        if self.channel_energy_fraction is not None:
            check.check_number("channel_energy_fraction", self.channel_energy_fraction, low=0.0, high=1.0,
                               low_open=True, high_open=True)


@dataclass(frozen=True)
class LoadingSpec:
    control: str
    time_s: tuple[float, ...]
    value: tuple[float, ...]
    steps: int = reference_default("loading", "steps")
    max_step_s: float | None = None
    #: the programmed displacement at which the tool meets the tissue (a record that starts in the air): the
    #: tissue sees value - onset_mm from then on (:meth:`tool_depth_mm_at`)
    onset_mm: float = reference_default("loading", "onset_mm")

    def __post_init__(self):
        check = _Table("loading")
        check.check_string("control", self.control, CONTROLS)
        time_s, value = self.time_s, self.value
        check.check_given("time_s", time_s)
        check.check_numbers("time_s", time_s, min_length=2)
        check.check_given("value", value)
        check.check_numbers("value", value)
        if time_s[0] != 0.0:
            raise check.error("time_s", "must start at 0", list(time_s))
        if any(b <= a for a, b in zip(time_s, time_s[1:])):
            raise check.error("time_s", "must increase", list(time_s))
        if len(value) != len(time_s):
            raise check.error("value", f"must have as many values as time_s ({len(time_s)})", list(value))
        if value[0] != 0.0:
            raise check.error("value", "must start at 0 (the simulation starts from the undeformed state)",
                              list(value))
        check.check_integer("steps", self.steps, low=1)
        if self.max_step_s is not None:
            check.check_number("max_step_s", self.max_step_s, low=0.0, low_open=True)
        check.check_number("onset_mm", self.onset_mm, low=0.0)
        if self.onset_mm > 0.0 and self.control != "displacement":
            raise check.error("onset_mm", "applies to control = 'displacement' (under force control the tool "
                              "carries the programmed force from the start)", self.onset_mm)
        if self.onset_mm > 0.0 and self.onset_mm >= max(self.value):
            raise check.error("onset_mm", f"must be below the largest value {max(self.value):g} mm, or the tool "
                              "never meets the tissue", self.onset_mm)

    def tool_depth_mm_at(self, t_s):
        """The tool's depth into the tissue (mm) under displacement control: the programmed value less the
        contact onset, negative while the tool is still in the air."""
        return self.value_at(t_s) - self.onset_mm

    @property
    def value_unit(self) -> str:
        return "mm" if self.control == "displacement" else "N"

    @property
    def end_time_s(self) -> float:
        return self.time_s[-1]

    def value_at(self, t_s):
        """Prescribed displacement (mm) or force (N) at ``t_s``, piecewise linear; held constant past the end."""
        result = np.interp(t_s, self.time_s, self.value)
        return float(result) if np.ndim(result) == 0 else result

    def rate_at(self, t_s: float) -> float:
        """d(value)/dt (mm/s or N/s) of the segment that ends at or contains ``t_s`` (the first one at t = 0);
        0 past the end."""
        t = np.asarray(self.time_s)
        at = t_s - 1e-9 * t[-1]  # an output time a rounding past a breakpoint still belongs to the segment before
        if at > t[-1]:
            return 0.0
        i = int(np.clip(np.searchsorted(t, at, side="left"), 1, t.size - 1))
        return float((self.value[i] - self.value[i - 1]) / (t[i] - t[i - 1]))

    @property
    def num_steps(self) -> int:
        if self.max_step_s is None:
            return self.steps
        return max(self.steps, math.ceil(self.end_time_s / self.max_step_s - 1e-9))

    def step_times_s(self) -> np.ndarray:
        """End times of the load steps: ``num_steps`` evenly spaced times in (0, end_time_s]."""
        n = self.num_steps
        times = self.end_time_s * np.arange(1, n + 1) / n
        times[-1] = self.end_time_s
        return times


@dataclass(frozen=True)
class OutputSpec:
    dir: str
    track_points_mm: tuple[tuple[float, float], ...] = tuple(reference_default("output", "track_points_mm"))

    def __post_init__(self):
        check = _Table("output")
        check.check_string("dir", self.dir)
        if not self.dir:
            raise check.error("dir", "must not be empty", self.dir)


@dataclass(frozen=True)
class ContactSpec:
    penalty_scale: float = field(default=reference_default("solver.contact", "penalty_scale"),
                                 metadata=_stated_when(_contact_when_penalty_is_stated))
    augmentations: int = field(default=reference_default("solver.contact", "augmentations"),
                               metadata=_stated_when(_contact_when_penalty_is_stated))
    penetration_tolerance_mm: float = field(default=reference_default("solver.contact", "penetration_tolerance_mm"),
                                            metadata=_stated_when(_contact_when_penalty_is_stated))
    friction_slip_mm: float = reference_default("solver.contact", "friction_slip_mm")
    # penetration over which the pressure is C1-smoothed (0: plain penalty)
    penalty_smoothing_mm: float = field(default=reference_default("solver.contact", "penalty_smoothing_mm"),
                                        metadata=_stated_when(_contact_when_penalty_is_stated))
    push_held_tissue: bool = field(default=reference_default("solver.contact", "push_held_tissue"),
                                   metadata=_stated_when(_contact_when_penalty_is_stated))
    # the length the penalty divides the shear modulus by (None: the mesh's smallest cell diameter)
    penalty_length_mm: float | None = field(default=reference_default("solver.contact", "penalty_length_mm"),
                                            metadata=_stated_when(_contact_when_penalty_is_stated))

    def __post_init__(self):
        check = _Table("solver.contact")
        check.check_boolean("push_held_tissue", self.push_held_tissue)
        if self.penalty_length_mm is not None:
            check.check_number("penalty_length_mm", self.penalty_length_mm, low=0.0, low_open=True)
        check.check_number("penalty_scale", self.penalty_scale, low=0.0, low_open=True)
        check.check_integer("augmentations", self.augmentations, low=0)
        check.check_number("penetration_tolerance_mm", self.penetration_tolerance_mm, low=0.0, low_open=True)
        check.check_number("friction_slip_mm", self.friction_slip_mm, low=0.0, low_open=True)
        check.check_number("penalty_smoothing_mm", self.penalty_smoothing_mm, low=0.0)
        if self.augmentations > 0 and self.penalty_smoothing_mm > 2.0 * self.penetration_tolerance_mm:
            raise check.error("penalty_smoothing_mm", "must be at most twice penetration_tolerance_mm "
                              f"({self.penetration_tolerance_mm:g} mm) with augmentations: the smoothed augmented "
                              "contact presses across a gap of up to half its length", self.penalty_smoothing_mm)


@dataclass(frozen=True)
class SolverSpec:
    formulation: str = reference_default("solver", "formulation")
    degree: int = reference_default("solver", "degree")
    quadrature_degree: int | None = reference_default("solver", "quadrature_degree")
    max_cutbacks: int = reference_default("solver", "max_cutbacks")
    fallback_line_search: str = reference_default("solver", "fallback_line_search")
    snes: Mapping[str, Any] = field(default_factory=lambda: types.MappingProxyType({}))
    contact: ContactSpec = field(default_factory=ContactSpec)

    @property
    def fallback_line_search_type(self) -> str | None:
        """The fallback's PETSc line search type, None for 'none'."""
        return None if self.fallback_line_search == "none" else self.fallback_line_search

    def __post_init__(self):
        check = _Table("solver")
        check.check_string("formulation", self.formulation, FORMULATIONS)
        check.check_integer("degree", self.degree, low=1)
        if self.formulation == "mixed" and self.degree < 2:
            raise check.error("degree", "must be at least 2 for formulation = 'mixed' (Taylor-Hood)", self.degree)
        if self.quadrature_degree is not None:
            check.check_integer("quadrature_degree", self.quadrature_degree, low=1)
        check.check_integer("max_cutbacks", self.max_cutbacks, low=0)
        check.check_string("fallback_line_search", self.fallback_line_search, ("none", *LINE_SEARCH_TYPES))
        snes = _Table("solver.snes")
        for key, value in self.snes.items():
            if key.startswith("-"):
                raise snes.error(key, f"must be given without the leading '-' ({key.lstrip('-')})", value)
            if not key.replace("_", "").isalnum() or not key[0].isalpha():
                raise snes.error(repr(key), "is not a PETSc option name", value)
            if not isinstance(value, (str, int, float, bool)):
                raise snes.error(key, "must be a string, number or boolean", value)


# --- the sections against each other -----------------------------------------------------------------------------

def _check_tool_fits(radius: float, geometry: GeometrySpec) -> None:
    """The tool's radius against the channel and the sides (a file's reader checks it before the tool's tip)."""
    check = _Table("tool")
    if radius <= geometry.channel_radius_mm:
        raise check.error("radius_mm", f"makes the tool (radius {radius:g} mm) no wider than the pre-cut channel "
                          f"([geometry] channel_radius_mm = {geometry.channel_radius_mm:g})", radius)
    half = geometry.lateral_half_size_mm
    if radius >= half:
        raise check.error("radius_mm", f"makes the tool (radius {radius:g} mm) as wide as the geometry (lateral half "
                          f"size {half:g} mm)", radius)


def _check_fracture_fits(fracture: FractureSpec | None, tool: ToolSpec, geometry: GeometrySpec) -> None:
    if fracture is None:
        return
    check = _Table("fracture")
    if not _is_needle(tool):
        raise check.error(None, _needles_only(tool.kind, "[tool] "), dataclasses.asdict(fracture))
    if fracture.enabled and fracture.toughness_J_m2 is None:
        raise check.error("toughness_J_m2", f"is required for a needle of diameter {tool.diameter_mm:g} mm (Gokgol "
                          "Table 2 has 2, 3, 4 and 5 mm)")
    fraction = fracture.channel_energy_fraction
    if fraction is not None and (not _is_block(geometry) or not fracture.enabled):
        raise check.error("channel_energy_fraction", CHANNEL_FRACTION_APPLIES, fraction)


def _check_shaft_friction_has_crack(tool: ToolSpec, fracture: FractureSpec | None) -> None:
    if tool.shaft_friction is not None and not (fracture is not None and fracture.enabled):
        raise ScenarioError.at("tool.shaft_friction", None, "acts along the opened crack faces: it needs [fracture] "
                               "enabled = true", tool.shaft_friction)


def _check_held_tissue_has_crack(solver: SolverSpec, fracture: FractureSpec | None) -> None:
    if solver.contact.push_held_tissue and not (fracture is not None and fracture.enabled):
        raise ScenarioError.at("solver.contact", "push_held_tissue", "pushes the tissue held on a crack path: it "
                               "needs [fracture] enabled = true", True)
    if fracture is not None and _when_cohesive(fracture):
        # the penalty and its smoothing follow the cohesive law; the held line and the augmented contact are the
        # node-release path's (compared with the defaults: a value that differs was given)
        for key in ("penalty_scale", "augmentations", "penetration_tolerance_mm", "push_held_tissue",
                    "penalty_length_mm", "penalty_smoothing_mm"):
            value = getattr(solver.contact, key)
            if value != reference_default("solver.contact", key):
                raise ScenarioError.at("solver.contact", key, "has no effect with [fracture] model = \"cohesive\": "
                                       "the penalty is [fracture] contact_stiffness_ratio x the cohesive law's "
                                       "initial stiffness, smoothed over [fracture] contact_smoothing_ratio x "
                                       "its penetration at the law's strength, and the path has no held line", value)
    if fracture is not None and fracture.enabled and fracture.tip_cuts and not solver.contact.push_held_tissue:
        raise ScenarioError.at("fracture", "tip_cuts", "cuts the held front when the tip's push on it reaches J x "
                               "the crack area per mm: it needs [solver.contact] push_held_tissue = true", True)


def _check_loading_fits(loading: LoadingSpec, geometry: GeometrySpec) -> None:
    reach = max(loading.value) - loading.onset_mm
    if loading.control == "displacement" and reach >= geometry.height_mm:
        raise ScenarioError.at("loading", "value", f"reaches {reach:g} mm, through the whole height "
                               f"{geometry.height_mm:g} mm", list(loading.value))


def _check_soft_inclusion_inside(soft: SoftInclusionSpec | None, geometry: GeometrySpec) -> None:
    if soft is None:
        return
    lo, hi = geometry.x_range_mm
    if not geometry.contains((soft.x_mm, soft.y_mm)):
        raise ScenarioError.at("material.soft_inclusion", None, f"centre ({soft.x_mm:g}, {soft.y_mm:g}) mm lies "
                               f"outside the geometry (x in [{lo:g}, {hi:g}], y in [0, {geometry.height_mm:g}])",
                               _plain(dataclasses.asdict(soft)))


def _check_points_inside(output: OutputSpec, geometry: GeometrySpec) -> None:
    lo, hi = geometry.x_range_mm
    for i, point in enumerate(output.track_points_mm):
        if not geometry.contains(point):
            raise ScenarioError.at("output", f"track_points_mm[{i}]", f"lies outside the geometry (x in [{lo:g}, "
                                   f"{hi:g}], y in [0, {geometry.height_mm:g}])", list(point))


def _check_solver_fits(solver: SolverSpec, material: MaterialSpec) -> None:
    if solver.formulation == "mixed" and not material.has_isochoric_split:
        raise ScenarioError.at("solver", "formulation", f"'mixed' needs a law with an isochoric/volumetric split; "
                               f"model {material.model!r}" + (" with a Prony series" if material.viscous else "")
                               + " has none", solver.formulation)
    if solver.formulation == "mixed" and material.options.get("volumetric", "quadratic") != "quadratic":
        # the u-p form p (J - 1) - p^2 / 2k is the quadratic energy once p is eliminated, whatever the option says
        raise ScenarioError.at("material.options", "volumetric", "must be 'quadratic' (or left out) with [solver] "
                               "formulation = 'mixed': its pressure field enforces k/2 (J - 1)^2",
                               material.options["volumetric"])


@dataclass(frozen=True)
class Scenario:
    geometry: GeometrySpec
    material: MaterialSpec
    tool: ToolSpec
    loading: LoadingSpec
    output: OutputSpec
    solver: SolverSpec = field(default_factory=SolverSpec)
    fracture: FractureSpec | None = None
    title: str = field(default="", metadata=_stated_when(lambda s, _: bool(s.title)))
    description: str = field(default="", metadata=_stated_when(lambda s, _: bool(s.description)))
    source: str = field(default="<dict>", compare=False)

    def __post_init__(self):
        with _from_source(self.source):
            _check_tool_fits(self.tool.radius_mm, self.geometry)
            _check_fracture_fits(self.fracture, self.tool, self.geometry)
            _check_shaft_friction_has_crack(self.tool, self.fracture)
            _check_held_tissue_has_crack(self.solver, self.fracture)
            _check_loading_fits(self.loading, self.geometry)
            _check_points_inside(self.output, self.geometry)
            _check_soft_inclusion_inside(self.material.soft_inclusion, self.geometry)
            _check_solver_fits(self.solver, self.material)

    @property
    def has_crack(self) -> bool:
        return self.fracture is not None and self.fracture.enabled

    @property
    def has_cohesive_crack(self) -> bool:
        """A crack path held by a cohesive law ([fracture] model = "cohesive")."""
        return self.has_crack and self.fracture.model == "cohesive"

    @property
    def name(self) -> str:
        """The source file's stem (``<dict>`` -> ``scenario``)."""
        stem = Path(self.source).stem
        return stem if stem and not self.source.startswith("<") else "scenario"

    # -- reading -----------------------------------------------------------------------------------------
    @classmethod
    def from_toml(cls, path: str | Path) -> "Scenario":
        source = str(path)
        try:
            text = Path(path).read_text(encoding="utf-8")
        except OSError as error:
            raise ScenarioError(f"{source}: cannot read the scenario file ({error.strerror or error})") from None
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as error:
            raise ScenarioError(f"{source}: not valid TOML: {error}") from None
        return cls.from_dict(data, source=source)

    @classmethod
    def from_dict(cls, data: Mapping, source: str = "<dict>") -> "Scenario":
        """Read and check a scenario in the file's layout, section by section: each is checked against those read
        before it as soon as it is read (the Scenario checks the same again when it is constructed)."""
        if not isinstance(data, Mapping):
            raise ScenarioError(f"{source}: a scenario must be a table, got {_show(data)}")
        for key, value in data.items():
            if key in TOP_LEVEL_STRINGS:
                if not isinstance(value, str):
                    raise ScenarioError(f"{source}: {key} must be a string, got {_show(value)}")
            elif key not in SECTIONS:
                hint = _suggest(key, SECTIONS).replace("mean ", "mean [").replace("?)", "]?)")
                raise ScenarioError(f"{source}: [{key}] is not a known section{hint}; known sections: "
                                    f"{', '.join(f'[{s}]' for s in SECTIONS)}, got {_show(value)}")
        for required in ("geometry", "material", "tool", "loading"):
            if required not in data:
                raise ScenarioError(f"{source}: section [{required}] is missing")

        geometry_section = _Section(source, "geometry", data["geometry"], GEOMETRY_KEYS)
        geometry = _read_geometry(geometry_section)
        tool = _read_tool(_Section(source, "tool", data["tool"], TOOL_KEYS, {"radius_mm": "diameter_mm"}), geometry)
        material = _read_material(_Section(source, "material", data["material"]), geometry)
        fracture = _read_fracture(source, data.get("fracture"), tool, geometry)
        with _from_source(source):
            _check_shaft_friction_has_crack(tool, fracture)
        if fracture is not None and fracture.channel_energy_fraction is not None:
            with geometry_section.reporting():
                geometry = _channel_from_energy_fraction(source, geometry, material, tool, fracture)
        loading = _read_loading(_Section(source, "loading", data["loading"], LOADING_KEYS), geometry)
        default_stem = Path(source).stem if not source.startswith("<") else "scenario"
        output = _read_output(_Section(source, "output", data.get("output", {}), OUTPUT_KEYS), geometry, default_stem)
        solver = _read_solver(_Section(source, "solver", data.get("solver", {}), SOLVER_KEYS), material)
        return cls(geometry=geometry, material=material, tool=tool, loading=loading, output=output, solver=solver,
                   fracture=fracture, title=data.get("title", reference_default("", "title")),
                   description=data.get("description", reference_default("", "description")),
                   source=source)

    def with_changes(self, changes: Mapping[str, Any]) -> "Scenario":
        """This scenario with the values at dotted key paths replaced (``{"material.C10_Pa": 500.0,
        "material.prony.alpha": [0.3, 0.2], "tool.friction_coefficient": 0.3}``; None removes a key, which then
        takes its default; a section's name with a table replaces the whole section, ``{"material": {"model":
        "linear_elastic", "E_Pa": 3000.0, "poisson": 0.45}}``), read and checked like a file: a bad path or value
        raises ScenarioError naming it."""
        data = self.to_dict()
        for path, value in changes.items():
            keys = str(path).split(".")
            if len(keys) == 1 and keys[0] in TOP_LEVEL_STRINGS:
                data[keys[0]] = value
                continue
            if len(keys) == 1 and keys[0] in SECTIONS and isinstance(value, Mapping):
                data[keys[0]] = _plain(dict(value))
                continue
            if len(keys) < 2 or keys[0] not in SECTIONS:
                raise ScenarioError(f"{self.source}: change {path!r} is not a [section] key path (sections: "
                                    f"{', '.join(SECTIONS)}), got {_show(value)}")
            table = data
            for key in keys[:-1]:
                inner = table.setdefault(key, {})
                if not isinstance(inner, dict):
                    raise ScenarioError(f"{self.source}: change {path!r}: {key} is a value, not a table, got "
                                        f"{_show(value)}")
                table = inner
            if value is None:
                table.pop(keys[-1], None)  # None: the key as if left out of the file (its default)
            else:
                table[keys[-1]] = _plain(value)
        return Scenario.from_dict(data, source=self.source)

    # -- writing -------------------------------------------------------------------------------------------
    def to_dict(self) -> dict:
        """The resolved scenario as JSON-able data in the file's layout (``from_dict`` reads it back): every field
        of every spec, but the keys a file of this kind does not state (see the fields' metadata)."""
        return _table(self, self)

    def to_toml(self) -> str:
        """The resolved scenario as a TOML file, every default filled in: :meth:`from_toml` reads it back to an
        equal scenario (a run's results keep it as ``scenario.toml``)."""
        import tomli_w

        heading = " ".join(f"{self.title or self.name}: as run, every default filled in (from {self.source})"
                           .splitlines())  # a title may hold a newline; the comment must stay one line
        header = f"# {heading}\n"
        return header + tomli_w.dumps(self.to_dict())


# --- section readers: what only a file has (unknown keys, TOML's types, defaults, keys that do not apply) ---------

def _read_geometry(sec: _Section) -> GeometrySpec:
    kind = sec.string("kind", required=True, choices=GEOMETRY_KINDS)
    mode = sec.string("mode", MODES_BY_KIND[kind][0])
    height = sec.number("height_mm")
    block = kind == "axisymmetric_block"
    for key in SLAB_ONLY_KEYS if block else BLOCK_ONLY_KEYS:
        sec.forbid(key, _kind_only("plane_slab" if block else "axisymmetric_block"))
    radius = sec.number("radius_mm")
    channel = sec.number("channel_radius_mm", _default(GeometrySpec, "channel_radius_mm"))
    width, thickness = sec.number("width_mm"), sec.number("thickness_mm")
    side_condition = sec.string("side_condition", _default(GeometrySpec, "side_condition"))
    structured = sec.boolean("structured", _default(GeometrySpec, "structured"))
    coarse = sec.boolean("coarse", _default(GeometrySpec, "coarse"))
    half = sec.boolean("half", _default(GeometrySpec, "half"))
    if coarse:
        sec.forbid("mesh_size_mm", COARSE_MESH_SIZE)
        mesh_size = None if width is None else width / KOBAYASHI_COARSE_DIVISIONS
    else:
        mesh_size = sec.number("mesh_size_mm", reference_default("geometry", "mesh_size_mm"))
    if coarse or structured:
        for key in REFINE_KEYS:
            sec.forbid(key, _off_the_grid(coarse))
        refine_size = refine_depth = refine_band = None
    else:
        refine_size = sec.number("refine_size_mm", 0.25 * mesh_size)
        refine_depth, refine_band = sec.number("refine_depth_mm"), sec.number("refine_band_mm")
    center, semi_axes = sec.number_list("inclusion_center_mm"), sec.number_list("inclusion_semi_axes_mm")
    sec.finish()
    with sec.reporting():
        return GeometrySpec(kind=kind, mode=mode, height_mm=height, mesh_size_mm=mesh_size,
                            refine_size_mm=refine_size, radius_mm=radius, width_mm=width, thickness_mm=thickness,
                            structured=structured, coarse=coarse, half=half, refine_depth_mm=refine_depth,
                            refine_band_mm=refine_band, channel_radius_mm=channel, inclusion_center_mm=center,
                            inclusion_semi_axes_mm=semi_axes, side_condition=side_condition)


def _read_material(sec: _Section, geometry: GeometrySpec) -> MaterialSpec:
    source = sec.source
    preset = sec.string("preset")
    model = sec.string("model", choices=tuple(_presets.MODELS))
    preset_prony = None
    if preset is not None:
        _check_preset(sec, preset)
        preset_model, parameters, preset_prony = _presets.preset_parameters(preset)
        if model is not None and model != preset_model:
            raise sec.error("model", f"contradicts preset {preset!r}, which is a {preset_model}", model)
        model = preset_model
        viscous = sec.boolean("viscous", reference_default("material", "viscous"))
    else:
        if model is None:
            raise sec.error("model", f"is required (one of {', '.join(_presets.MODELS)}) unless a preset is given")
        sec.forbid("viscous", "applies to presets only (give [material.prony] for a viscous law)")
        parameters, viscous = {}, False

    ratio = sec.number("inclusion_stiffness_ratio", _default(MaterialSpec, "inclusion_stiffness_ratio"))
    if sec.has("inclusion_stiffness_ratio") and not geometry.has_inclusion:
        raise sec.error("inclusion_stiffness_ratio", "has no effect: [geometry] has no inclusion",
                        sec.data["inclusion_stiffness_ratio"])

    prony_table = sec.table("prony")
    prony = None
    if prony_table is not None:
        psec = _Section(source, "material.prony", prony_table, PRONY_KEYS)
        alpha, tau_s = psec.number_list("alpha"), psec.number_list("tau_s")
        for key, values in (("alpha", alpha), ("tau_s", tau_s)):
            if values is None:
                raise psec.error(key, "is required")
        psec.finish()
        if preset is not None and not viscous:
            raise sec.error("viscous", "is false but [material.prony] is given", False)
        prony = {"alpha": alpha, "tau_s": tau_s}
    elif preset_prony is not None and viscous:
        prony = {"alpha": tuple(preset_prony["alpha"]), "tau_s": tuple(preset_prony["tau_s"])}

    soft_table = sec.table("soft_inclusion")
    soft = None
    if soft_table is not None:
        ssec = _Section(source, "material.soft_inclusion", soft_table, SOFT_INCLUSION_KEYS)
        values = {key: ssec.number(key) for key in SOFT_INCLUSION_KEYS}
        for key in ("y_mm", "radius_mm", "stiffness_ratio"):
            if values[key] is None:
                raise ssec.error(key, "is required")
        ssec.finish()
        if geometry.has_inclusion:
            raise sec.error("soft_inclusion", "and [geometry] inclusion_center_mm are two inclusions: give one",
                            soft_table)
        with ssec.reporting():
            soft = SoftInclusionSpec(**{k: v for k, v in values.items() if v is not None})

    options = sec.table("options") or {}
    # Any other key is a parameter; the spec checks names, values and ranges against the law's declarations.
    parameters = dict(parameters)
    for key, value in sec.data.items():
        if key not in MATERIAL_KEYS:
            sec.used.add(key)
            parameters[key] = float(value) if _is_number(value) else value
    for parameter in _presets.MODELS[model].parameters:
        if parameter.name not in parameters and parameter.default is not None:
            parameters[parameter.name] = float(parameter.default)
    sec.finish()
    with sec.reporting():
        return MaterialSpec(model=model, parameters=types.MappingProxyType(parameters),
                            prony=None if prony is None else types.MappingProxyType(prony), preset=preset,
                            options=types.MappingProxyType(dict(options)), inclusion_stiffness_ratio=ratio,
                            soft_inclusion=soft)


def _read_tool(sec: _Section, geometry: GeometrySpec) -> ToolSpec:
    kind = sec.string("kind", required=True, choices=TOOL_KINDS)
    radius = sec.number("radius_mm")
    diameter = sec.number("diameter_mm")
    if radius is not None and diameter is not None:
        raise sec.error("diameter_mm", "and radius_mm are both given: give one", diameter)
    if radius is None and diameter is None:
        what = "a needle needs diameter_mm" if kind == "needle" else f"a {kind} needs radius_mm or diameter_mm"
        raise sec.error(None, f"{what} (kind = {kind!r})")
    radius = radius if radius is not None else 0.5 * diameter
    with sec.reporting():
        _check_radius(_Table("tool"), radius)
        _check_tool_fits(radius, geometry)
    if kind == "needle":
        tip_angle = sec.number("tip_angle_deg", by_diameter(GOKGOL_TIP_ANGLE_DEG, 2.0 * radius))
        tip_radius = sec.number("tip_radius_mm", _default(ToolSpec, "tip_radius_mm"))
    else:
        for key in ("tip_angle_deg", "tip_radius_mm"):
            sec.forbid(key, _needles_only(kind))
        tip_angle, tip_radius = None, _default(ToolSpec, "tip_radius_mm")
    friction = sec.number("friction_coefficient", _default(ToolSpec, "friction_coefficient"))
    shaft, preset = _read_shaft_friction(sec, kind)
    sec.finish()
    with sec.reporting():
        return ToolSpec(kind=kind, radius_mm=radius, tip_angle_deg=tip_angle, friction_coefficient=friction,
                        tip_radius_mm=tip_radius, shaft_friction=shaft, shaft_friction_preset=preset)


def _read_shaft_friction(tool: _Section, kind: str):
    """([tool.shaft_friction]'s Karnopp parameters or None, its preset or None)."""
    data = tool.table("shaft_friction")
    if data is None:
        return None, None
    sec = _Section(tool.source, "tool.shaft_friction", data, ("preset", *SHAFT_FRICTION_SIGNS))
    if kind != "needle":
        raise sec.error(None, _needles_only(kind, "[tool] "), dict(data))
    preset = sec.string("preset", choices=tuple(SHAFT_FRICTION_PRESETS))
    defaults = SHAFT_FRICTION_PRESETS.get(
        preset, {"half_band_mm_s": reference_default("tool.shaft_friction", "half_band_mm_s")})
    values = {key: sec.number(key, defaults.get(key)) for key in SHAFT_FRICTION_SIGNS}
    sec.finish()
    return types.MappingProxyType(values), preset


def _read_fracture(source: str, data, tool: ToolSpec, geometry: GeometrySpec) -> FractureSpec | None:
    if tool.kind != "needle":
        if data is not None:
            raise ScenarioError.at("fracture", None, _needles_only(tool.kind, "[tool] "), data, source=source)
        return None
    sec = _Section(source, "fracture", data if data is not None else {}, FRACTURE_KEYS)
    enabled = sec.boolean("enabled", _default(FractureSpec, "enabled"))
    toughness = sec.number("toughness_J_m2")
    if enabled and toughness is None:
        toughness = by_diameter(GOKGOL_TOUGHNESS_J_M2, tool.diameter_mm)
    defaults = {key: _default(FractureSpec, key)
                for key in ("increment_mm", "release_substeps", "release_ratio_step", "precut_mm")}
    increment = sec.number("increment_mm", defaults["increment_mm"])
    release_substeps = sec.integer("release_substeps", defaults["release_substeps"])
    release_ratio_step = sec.number("release_ratio_step", defaults["release_ratio_step"])
    precut = sec.number("precut_mm", defaults["precut_mm"])
    tip_cuts = sec.boolean("tip_cuts", _default(FractureSpec, "tip_cuts"))
    model = sec.string("model", _default(FractureSpec, "model"), choices=FRACTURE_MODELS)
    cohesive = {key: sec.number(key, _default(FractureSpec, key)) for key in COHESIVE_KEYS}
    if not enabled:
        for key in ("model", "release_substeps", "release_ratio_step", "precut_mm", "tip_cuts", *COHESIVE_KEYS):
            sec.forbid(key, "has no effect with enabled = false")
    elif model == "cohesive":
        for key in NODE_RELEASE_KEYS:
            sec.forbid(key, "has no effect with model = \"cohesive\" (a node-release path's)")
    else:
        for key in COHESIVE_KEYS:
            sec.forbid(key, "has no effect with model = \"node_release\" (a cohesive path's)")
    fraction = sec.number("channel_energy_fraction")
    sec.finish()
    with sec.reporting():
        fracture = FractureSpec(enabled=enabled, toughness_J_m2=toughness, model=model, increment_mm=increment,
                                release_substeps=release_substeps, release_ratio_step=release_ratio_step,
                                channel_energy_fraction=fraction, precut_mm=precut, tip_cuts=tip_cuts, **cohesive)
        _check_fracture_fits(fracture, tool, geometry)
    if fraction is not None and geometry.channel_radius_mm > 0.0:
        raise sec.error("channel_energy_fraction", "and [geometry] channel_radius_mm are both given: give one "
                        f"(channel_radius_mm = {geometry.channel_radius_mm:g})", fraction)
    return fracture


def _channel_from_energy_fraction(source: str, geometry: GeometrySpec, material: MaterialSpec, tool: ToolSpec,
                                  fracture: FractureSpec) -> GeometrySpec:
    """[geometry] with channel_radius_mm = the r0 whose opening to the needle stores ``channel_energy_fraction`` of
    J pi d per mm, for the scenario's own law (its instantaneous elastic part) and toughness; the geometry's checks
    then see that channel."""
    law_class = _presets.MODELS[material.model]
    if not law_class.has_isochoric_split:
        raise ScenarioError(f"{source}: [fracture] channel_energy_fraction gives no channel radius: the channel's "
                            f"energy needs a law with an isochoric energy; model {material.model!r} has none, got "
                            f"{fracture.channel_energy_fraction!r}")
    try:  # the instantaneous response: a Prony series' elastic base, whose parameters these are
        r0 = channel_radius_for_energy_fraction_mm(DecoupledLawValues(law_class, material.parameters),
                                                   tool.diameter_mm, fracture.toughness_J_m2,
                                                   fracture.channel_energy_fraction)
    except ValueError as error:
        raise ScenarioError(f"{source}: [fracture] channel_energy_fraction gives no channel radius: {error}, got "
                            f"{fracture.channel_energy_fraction!r}") from None
    return replace(geometry, channel_radius_mm=r0)


def _read_loading(sec: _Section, geometry: GeometrySpec) -> LoadingSpec:
    control = sec.string("control", reference_default("loading", "control"))
    time_s, value = sec.number_list("time_s"), sec.number_list("value")
    steps = sec.integer("steps", _default(LoadingSpec, "steps"))
    max_step = sec.number("max_step_s")
    onset = sec.number("onset_mm", _default(LoadingSpec, "onset_mm"))
    sec.finish()
    with sec.reporting():
        loading = LoadingSpec(control=control, time_s=time_s, value=value, steps=steps, max_step_s=max_step,
                              onset_mm=onset)
        _check_loading_fits(loading, geometry)
    return loading


def _read_output(sec: _Section, geometry: GeometrySpec, default_stem: str) -> OutputSpec:
    directory = sec.string("dir", f"results/{default_stem}")
    points = sec.raw("track_points_mm", reference_default("output", "track_points_mm"))
    ok = isinstance(points, (list, tuple)) and all(
        isinstance(p, (list, tuple)) and len(p) == 2 and all(_is_number(c) and math.isfinite(c) for c in p)
        for p in points)
    if not ok:
        raise sec.error("track_points_mm", "must be a list of [x, y] pairs of numbers", points)
    sec.finish()
    with sec.reporting():
        output = OutputSpec(dir=directory, track_points_mm=tuple((float(x), float(y)) for x, y in points))
        _check_points_inside(output, geometry)
    return output


def _read_solver(sec: _Section, material: MaterialSpec) -> SolverSpec:
    defaults = SolverSpec()
    formulation = sec.string("formulation", defaults.formulation)
    degree = sec.integer("degree", defaults.degree)
    quadrature = sec.integer("quadrature_degree", defaults.quadrature_degree)
    max_cutbacks = sec.integer("max_cutbacks", defaults.max_cutbacks)
    fallback_line_search = sec.string("fallback_line_search", defaults.fallback_line_search)
    snes = dict(sec.table("snes") or {})
    csec = _Section(sec.source, "solver.contact", sec.table("contact") or {}, CONTACT_KEYS)
    readers = {float: csec.number, int: csec.integer, bool: csec.boolean, type(None): csec.number}
    contact_values = {f.name: readers[type(f.default)](f.name, f.default) for f in dataclasses.fields(ContactSpec)}
    csec.finish()
    with csec.reporting():
        contact = ContactSpec(**contact_values)
    sec.finish()
    with sec.reporting():
        solver = SolverSpec(formulation=formulation, degree=degree, quadrature_degree=quadrature,
                            max_cutbacks=max_cutbacks, fallback_line_search=fallback_line_search,
                            snes=types.MappingProxyType(snes), contact=contact)
        _check_solver_fits(solver, material)
    return solver
