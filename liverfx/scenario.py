"""Scenario files: one TOML file describes one simulation (``liverfx run SCENARIO.toml``).

:meth:`Scenario.from_toml` reads and checks a file; every mistake raises :class:`ScenarioError` with a message
that names the file, the key path and the offending value, for example
``demos/x.toml: [loading] time_s must increase, got [0, 2, 1]``. Unknown sections and keys are errors too (a
misspelt key silently taking its default is the worst kind of wrong result). Units: mm, N, s; material
parameters in Pa as their names say. The parsed :class:`Scenario` is immutable; :meth:`Scenario.to_dict` gives
its resolved content (defaults filled in, presets expanded) as JSON-able data for ``summary.json``, and
``Scenario.from_dict(s.to_dict())`` gives ``s`` back.

Coordinates (those of liverfx.geometry): a ``plane_slab`` has x in [-width/2, width/2] (the half slab [0,
width/2]) and y in [0, height], the fixed rear at y = 0 and the front at y = height, where the tool enters at
x = 0 moving in -y. An ``axisymmetric_block`` has x = r in [channel radius, radius] and y = z in [0, height], the
fixed base at z = 0 and the tool entering the top face on the axis.
Displacement values and forces are positive into the tissue.

Keys and defaults (``-`` means required; "Table 2" is Gokgol 2012 Table 2's average toughness per diameter, the
tip angles are Gokgol's 12/18/24/30 degrees for the 2/3/4/5 mm needles):

======================  ===========================  ==========================================================
key                     default                      meaning and allowed values
======================  ===========================  ==========================================================
title, description      ""                           free text (top level), used in plot titles and summaries
[geometry] kind         -                            ``axisymmetric_block`` | ``plane_slab``
mode                    from kind                    axisymmetric_block: ``axisymmetric`` only; plane_slab:
                                                     ``plane_stress`` (default) | ``plane_strain``
radius_mm               - (axisymmetric_block)       block radius, > 0
width_mm, thickness_mm  - (plane_slab)               slab width and out-of-plane thickness, > 0
height_mm               -                            block/slab height, > 0
mesh_size_mm            2.0                          element size away from the tool, <= half the smallest side
refine_size_mm          mesh_size_mm / 4             element size along the tool path (equal segments of it,
                                                     the crack path), <= mesh_size_mm; none on the grids below
refine_depth_mm         the whole path               how far down from the entry point the path is refined
refine_band_mm          the builder's                width of the refined band around the path
channel_radius_mm       0                            axisymmetric_block only: a pre-cut channel r < r0 along the
                                                     axis (the crack path is then the wall r = r0)
structured              false                        plane_slab only: a regular grid of mesh_size_mm squares cut
                                                     into two triangles each; both sides multiples of
                                                     mesh_size_mm, an even number of columns
coarse                  false                        plane_slab only: Kobayashi's own mesh, 10 x 10 squares (121
                                                     nodes, 200 triangles); mesh_size_mm is then width / 10
half                    false                        plane_slab only: the half slab x in [0, width/2] with a
                                                     symmetry line at x = 0 (the plane crack model)
side_condition          ``free``                     the slab's side x = width/2 (and -width/2) or the block's
                                                     outer face x = radius: ``free`` | ``roller`` (held in x,
                                                     free in y: tissue confined by more tissue around it)
inclusion_center_mm     none                         [x, y] of an elliptic inclusion (the vena cava) and its
inclusion_semi_axes_mm  none                         [a, b] semi-axes along x and y; both or neither; inside the
                                                     slab or block. In the block (x = r) it is centred on the
                                                     axis (x = 0: a spheroid) or lies in x - a > r0 (a ring),
                                                     and stays below the refined needle path
[material] model        - (or from preset)           ``linear_elastic`` | ``neo_hookean`` | ``mooney_rivlin_5``
                                                     | ``kobayashi_fractional``
preset                  none                         a name of liverfx.materials.presets.PRESETS; other keys
                                                     of [material] and [material.prony] then override it
<parameter>_Pa, ...     the law's defaults           any other key is a parameter of the model (C10_Pa,
                                                     bulk_modulus_Pa, E0_Pa, eps0, a_eps, k, poisson, ...)
viscous                 true                         with a preset: false drops the preset's Prony series
inclusion_stiffness_    0.001                        the inclusion's law is this law with every *_Pa parameter
ratio                                                times this factor (Kobayashi: "approximately 0 Pa")
[material.prony]        none (preset's)              alpha = [...] (each in (0, 1), sum < 1), tau_s = [...] > 0
[material.options]      {}                           keyword options of the law (volumetric = "log_barrier",
                                                     history = "fast", ...)
[tool] kind             -                            ``flat_punch`` | ``smooth_punch`` | ``round_probe`` |
                                                     ``needle``
radius_mm, diameter_mm  -                            one of the two; smaller than the block radius/half width
tip_angle_deg           Gokgol's angle (needle)      needle only, in (0, 180); required for other diameters
tip_radius_mm           0.0                          needle only, in [0, diameter/2): the tip rounded with this
                                                     radius (0: sharp)
friction_coefficient    0.0                          >= 0; 0 for flat_punch (bonded) and smooth_punch (free)
[tool.shaft_friction]   none                         needle with a crack only: Okamura's modified Karnopp shaft
                                                     friction (eq. 4) per mm of shaft in contact with the opened
                                                     crack faces, added to the force on the needle. It replaces
                                                     Coulomb friction there (friction_coefficient must be 0).
                                                     preset = "okamura2004.bovine_liver" (Table I means) and/or
                                                     C_p_N_mm, D_p_N_mm, b_p_Ns_mm2 (>= 0), C_n_N_mm, D_n_N_mm,
                                                     b_n_Ns_mm2 (<= 0), half_band_mm_s = 0.005 (> 0)
[fracture] enabled      true (needle)                needle only; false: no crack (indentation by a needle)
toughness_J_m2          Table 2 by diameter          > 0; required for a diameter not in Table 2
increment_mm            1.0                          > 0; crack advance per release decision (mesh-independent)
release_substeps        16                           >= 1; substeps over which a released node's reaction
                                                     relaxes to zero (the freed energy's quadrature)
release_ratio_step      0.01                         > 0; before the first rupture a step is split so that the
                                                     release ratio (freed energy / J x area) grows by at most
                                                     this much per substep
channel_energy_fraction none                         in (0, 1), axisymmetric_block with a crack: the channel
                                                     radius r0 is the one whose opening to the needle stores
                                                     this share of J pi d per mm (for this law and J); then
                                                     [geometry] channel_radius_mm must be left out
[loading] control       ``displacement``             ``displacement`` (value in mm) | ``force`` (value in N)
time_s                  -                            breakpoints, from 0, strictly increasing
value                   -                            values at the breakpoints (piecewise linear), from 0
steps                   50                           number of evenly spaced load steps (t = 0 excluded)
max_step_s              none                         > 0: more steps if needed so that no step is longer
[output] dir            results/<file stem>          output folder (relative to the working directory)
track_points_mm         []                           [[x, y], ...] reference points whose displacement is
                                                     recorded; each inside the geometry
[solver] formulation    ``displacement``             ``displacement`` | ``mixed`` (Taylor-Hood u-p; laws with an
                                                     isochoric/volumetric split)
degree                  2                            displacement degree (>= 2 for mixed)
quadrature_degree       none                         none: liverfx.problem.default_quadrature_degree
max_cutbacks            6                            step halvings allowed before a step fails
[solver.snes]           {}                           PETSc options without the leading '-' and the prefix
                                                     (snes_rtol = 1e-8, ksp_type = "preonly", ...)
[solver.contact]        see ContactSpec              penalty_scale = 100.0 (penalty stiffness = scale * initial
                                                     shear modulus / element size), augmentations = 0 (augmented
                                                     Lagrangian updates per step; 0 = pure penalty),
                                                     penetration_tolerance_mm = 0.01, friction_slip_mm = 0.01
                                                     (regularisation slip of Coulomb friction),
                                                     penalty_smoothing_mm = 0 (penetration over which the
                                                     pressure is C1-smoothed; 0: the plain penalty)
======================  ===========================  ==========================================================
"""

from __future__ import annotations

import difflib
import math
import tomllib
import types
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from liverfx.fracture import channel_radius_for_energy_fraction_mm
from liverfx.materials import presets as _presets
from liverfx.materials.hyperelastic import DecoupledLawValues, ElasticLaw
from liverfx.materials.prony import checked_series
from liverfx.papers import (GOKGOL_TIP_ANGLE_DEG, GOKGOL_TOUGHNESS_J_M2, KOBAYASHI_COARSE_DIVISIONS,
                            OKAMURA_KARNOPP_BOVINE_LIVER)

GEOMETRY_KINDS = ("axisymmetric_block", "plane_slab")
MODES_BY_KIND = {"axisymmetric_block": ("axisymmetric",), "plane_slab": ("plane_stress", "plane_strain")}
TOOL_KINDS = ("flat_punch", "smooth_punch", "round_probe", "needle")
CONTROLS = ("displacement", "force")
FORMULATIONS = ("displacement", "mixed")


SECTIONS = ("geometry", "material", "tool", "fracture", "loading", "output", "solver")
TOP_LEVEL_STRINGS = ("title", "description")


SLAB_ONLY_KEYS = ("width_mm", "thickness_mm", "structured", "coarse", "half")
BLOCK_ONLY_KEYS = ("radius_mm", "channel_radius_mm")
GEOMETRY_KEYS = ("kind", "mode", "height_mm", "mesh_size_mm", "refine_size_mm", "refine_depth_mm", "refine_band_mm",
                 "side_condition", *BLOCK_ONLY_KEYS, *SLAB_ONLY_KEYS, "inclusion_center_mm", "inclusion_semi_axes_mm")
SIDE_CONDITIONS = ("free", "roller")
TOOL_KEYS = ("kind", "radius_mm", "diameter_mm", "tip_angle_deg", "tip_radius_mm", "friction_coefficient",
             "shaft_friction")
#: [tool.shaft_friction]: Okamura's Karnopp parameters (liverfx.contact.KarnoppShaftFriction) and their sign.
SHAFT_FRICTION_SIGNS = {"C_p_N_mm": 1, "D_p_N_mm": 1, "b_p_Ns_mm2": 1, "C_n_N_mm": -1, "D_n_N_mm": -1,
                        "b_n_Ns_mm2": -1, "half_band_mm_s": 1}
SHAFT_FRICTION_PRESETS = {"okamura2004.bovine_liver": OKAMURA_KARNOPP_BOVINE_LIVER}
FRACTURE_KEYS = ("enabled", "toughness_J_m2", "increment_mm", "release_substeps", "release_ratio_step",
                 "channel_energy_fraction")
LOADING_KEYS = ("control", "time_s", "value", "steps", "max_step_s")
OUTPUT_KEYS = ("dir", "track_points_mm")
SOLVER_KEYS = ("formulation", "degree", "quadrature_degree", "max_cutbacks", "snes", "contact")
CONTACT_KEYS = ("penalty_scale", "augmentations", "penetration_tolerance_mm", "friction_slip_mm", "penalty_smoothing_mm")
PRONY_KEYS = ("alpha", "tau_s")
MATERIAL_KEYS = ("model", "preset", "viscous", "inclusion_stiffness_ratio", "prony", "options")  # + parameters


class ScenarioError(ValueError):
    """A scenario file or dict is invalid; the message names the source, the key path and the value."""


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


def _lookup(table: Mapping, diameter_mm: float):
    for key, value in table.items():
        if math.isclose(key, diameter_mm, rel_tol=0.0, abs_tol=1e-9):
            return value
    return None


class _Section:
    """Typed access to one TOML table; every getter consumes its key and ``finish`` rejects the rest."""

    def __init__(self, source: str, name: str, data, known: tuple[str, ...] | None = None):
        self.source, self.name = source, name
        if not isinstance(data, Mapping):
            raise ScenarioError(f"{source}: [{name}] must be a table, got {_show(data)}")
        self.data = dict(data)
        self.used: set[str] = set()
        self.known = known
        if known is not None:  # before any "is required": a misspelt key is the likelier mistake
            for key in self.data:
                if key not in known:
                    self._unknown(key, known)

    def _unknown(self, key: str, known) -> None:
        raise self.error(key, f"is not a known key{_suggest(key, known)}; known keys: {', '.join(known)}",
                         self.data[key])

    def error(self, key: str | None, message: str, value=None, *, show_value: bool = True) -> ScenarioError:
        where = f"[{self.name}]" + (f" {key}" if key else "")
        got = f", got {_show(value)}" if show_value else ""
        return ScenarioError(f"{self.source}: {where} {message}{got}")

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
            raise self.error(key, f"is required{hint}", show_value=False)
        return False, None

    def number(self, key: str, default=None, *, required: bool = False, low: float | None = None,
               high: float | None = None, low_open: bool = False, high_open: bool = False) -> float | None:
        present, value = self._take(key, required)
        if not present:
            return default
        if not _is_number(value) or not math.isfinite(value):
            raise self.error(key, "must be a finite number", value)
        value = float(value)
        if low is not None and (value < low or (low_open and value == low)):
            raise self.error(key, f"must be {'>' if low_open else '>='} {low:g}", value)
        if high is not None and (value > high or (high_open and value == high)):
            raise self.error(key, f"must be {'<' if high_open else '<='} {high:g}", value)
        return value

    def integer(self, key: str, default=None, *, low: int | None = None) -> int | None:
        present, value = self._take(key)
        if not present:
            return default
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(key, "must be an integer", value)
        if low is not None and value < low:
            raise self.error(key, f"must be >= {low}", value)
        return value

    def string(self, key: str, default=None, *, choices: tuple[str, ...] | None = None,
               required: bool = False) -> str | None:
        present, value = self._take(key, required, f" (one of {', '.join(choices)})" if choices else "")
        if not present:
            return default
        if not isinstance(value, str):
            raise self.error(key, "must be a string", value)
        if choices is not None and value not in choices:
            raise self.error(key, f"must be one of {', '.join(choices)}", value)
        return value

    def boolean(self, key: str, default: bool) -> bool:
        present, value = self._take(key)
        if not present:
            return default
        if not isinstance(value, bool):
            raise self.error(key, "must be true or false", value)
        return value

    def number_list(self, key: str, *, required: bool = False, length: int | None = None,
                    min_length: int = 0) -> tuple[float, ...] | None:
        present, value = self._take(key, required)
        if not present:
            return None
        if not isinstance(value, (list, tuple)) or not all(_is_number(v) and math.isfinite(v) for v in value):
            raise self.error(key, "must be a list of finite numbers", value)
        if length is not None and len(value) != length:
            raise self.error(key, f"must have {length} values", value)
        if len(value) < min_length:
            raise self.error(key, f"must have at least {min_length} values", value)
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


# --- the specs ---------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class GeometrySpec:
    kind: str
    mode: str
    height_mm: float
    mesh_size_mm: float
    refine_size_mm: float | None          # None on the structured grids (coarse, structured)
    radius_mm: float | None = None
    width_mm: float | None = None
    thickness_mm: float | None = None
    structured: bool = False
    coarse: bool = False
    half: bool = False
    refine_depth_mm: float | None = None
    refine_band_mm: float | None = None
    channel_radius_mm: float = 0.0
    inclusion_center_mm: tuple[float, float] | None = None
    inclusion_semi_axes_mm: tuple[float, float] | None = None
    side_condition: str = "free"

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


@dataclass(frozen=True)
class MaterialSpec:
    model: str
    parameters: Mapping[str, float]
    prony: Mapping[str, tuple[float, ...]] | None = None
    preset: str | None = None
    options: Mapping[str, Any] = field(default_factory=lambda: types.MappingProxyType({}))
    inclusion_stiffness_ratio: float = 1e-3

    @property
    def viscous(self) -> bool:
        return self.prony is not None

    @property
    def has_isochoric_split(self) -> bool:
        """Whether the law's energy is an isochoric part plus a volumetric one (the mixed formulation needs it); a
        Prony series' stress is no energy's derivative."""
        return not self.viscous and _presets.MODELS[self.model].has_isochoric_split

    def build(self, **options):
        """The liverfx law (with its Prony series, if any); ``options`` add to or override [material.options]."""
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


@dataclass(frozen=True)
class ToolSpec:
    kind: str
    radius_mm: float
    tip_angle_deg: float | None = None
    friction_coefficient: float = 0.0
    tip_radius_mm: float = 0.0
    #: Okamura's Karnopp shaft friction: the keys of SHAFT_FRICTION_SIGNS -> value, or None (off)
    shaft_friction: Mapping[str, float] | None = None
    shaft_friction_preset: str | None = None

    @property
    def diameter_mm(self) -> float:
        return 2.0 * self.radius_mm


@dataclass(frozen=True)
class FractureSpec:
    enabled: bool = True
    toughness_J_m2: float | None = None
    increment_mm: float = 1.0  # crack advance per release decision (a physical length: mesh-independent)
    release_substeps: int = 16  # substeps of a release path (ContactInsertion's release_substeps)
    release_ratio_step: float = 0.01  # largest growth of the release ratio per substep before the first rupture
    #: the axis channel's radius r0 chosen so that opening it to the needle stores this share of J pi d per mm;
    #: [geometry] channel_radius_mm then holds the r0 it gives (fracture.channel_radius_for_energy_fraction_mm)
    channel_energy_fraction: float | None = None


@dataclass(frozen=True)
class LoadingSpec:
    control: str
    time_s: tuple[float, ...]
    value: tuple[float, ...]
    steps: int = 50
    max_step_s: float | None = None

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
    track_points_mm: tuple[tuple[float, float], ...] = ()


@dataclass(frozen=True)
class ContactSpec:
    penalty_scale: float = 100.0
    augmentations: int = 0
    penetration_tolerance_mm: float = 0.01
    friction_slip_mm: float = 0.01
    penalty_smoothing_mm: float = 0.0  # penetration over which the pressure is C1-smoothed (0: plain penalty)


@dataclass(frozen=True)
class SolverSpec:
    formulation: str = "displacement"
    degree: int = 2
    quadrature_degree: int | None = None
    max_cutbacks: int = 6
    snes: Mapping[str, Any] = field(default_factory=lambda: types.MappingProxyType({}))
    contact: ContactSpec = field(default_factory=ContactSpec)


@dataclass(frozen=True)
class Scenario:
    geometry: GeometrySpec
    material: MaterialSpec
    tool: ToolSpec
    loading: LoadingSpec
    output: OutputSpec
    solver: SolverSpec = field(default_factory=SolverSpec)
    fracture: FractureSpec | None = None
    title: str = ""
    description: str = ""
    source: str = field(default="<dict>", compare=False)

    @property
    def has_crack(self) -> bool:
        return self.fracture is not None and self.fracture.enabled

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

        geometry = _parse_geometry(_Section(source, "geometry", data["geometry"], GEOMETRY_KEYS))
        tool = _parse_tool(_Section(source, "tool", data["tool"], TOOL_KEYS), geometry)
        material = _parse_material(_Section(source, "material", data["material"]), geometry)
        fracture = _parse_fracture(source, data.get("fracture"), tool, geometry)
        if tool.shaft_friction is not None and not (fracture is not None and fracture.enabled):
            raise ScenarioError(f"{source}: [tool.shaft_friction] acts along the opened crack faces: it needs "
                                f"[fracture] enabled = true, got {_show(dict(tool.shaft_friction))}")
        if fracture is not None and fracture.channel_energy_fraction is not None:
            geometry = _channel_from_energy_fraction(source, geometry, material, tool, fracture)
        loading = _parse_loading(_Section(source, "loading", data["loading"], LOADING_KEYS), geometry)
        default_stem = Path(source).stem if not source.startswith("<") else "scenario"
        output = _parse_output(_Section(source, "output", data.get("output", {}), OUTPUT_KEYS), geometry, default_stem)
        solver = _parse_solver(_Section(source, "solver", data.get("solver", {}), SOLVER_KEYS), material)
        return cls(geometry=geometry, material=material, tool=tool, loading=loading, output=output, solver=solver,
                   fracture=fracture, title=data.get("title", ""), description=data.get("description", ""),
                   source=source)

    def with_changes(self, changes: Mapping[str, Any]) -> "Scenario":
        """This scenario with the values at dotted key paths replaced (``{"material.C10_Pa": 500.0,
        "material.prony.alpha": [0.3, 0.2], "tool.friction_coefficient": 0.3}``; None removes a key, which then
        takes its default), read and checked like a file: a bad path or value raises ScenarioError naming it."""
        data = self.to_dict()
        for path, value in changes.items():
            keys = str(path).split(".")
            if len(keys) == 1 and keys[0] in TOP_LEVEL_STRINGS:
                data[keys[0]] = value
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
        """The resolved scenario as JSON-able data in the file's layout (``from_dict`` reads it back)."""
        g = self.geometry
        geometry = {"kind": g.kind, "mode": g.mode, "height_mm": g.height_mm, "side_condition": g.side_condition}
        if not g.coarse:
            geometry["mesh_size_mm"] = g.mesh_size_mm
        for key in ("refine_size_mm", "refine_depth_mm", "refine_band_mm"):
            if getattr(g, key) is not None:
                geometry[key] = getattr(g, key)
        if g.kind == "axisymmetric_block":
            geometry.update(radius_mm=g.radius_mm, channel_radius_mm=g.channel_radius_mm)
        else:
            geometry.update(width_mm=g.width_mm, thickness_mm=g.thickness_mm, structured=g.structured,
                            coarse=g.coarse, half=g.half)
        if g.has_inclusion:
            geometry.update(inclusion_center_mm=list(g.inclusion_center_mm),
                            inclusion_semi_axes_mm=list(g.inclusion_semi_axes_mm))
        m = self.material
        material: dict[str, Any] = {"model": m.model}
        if m.preset is not None:
            material.update(preset=m.preset, viscous=m.viscous)
        material.update(dict(m.parameters))
        if g.has_inclusion:
            material["inclusion_stiffness_ratio"] = m.inclusion_stiffness_ratio
        if m.prony is not None:
            material["prony"] = {k: list(v) for k, v in m.prony.items()}
        if m.options:
            material["options"] = dict(m.options)
        t = self.tool
        tool: dict[str, Any] = {"kind": t.kind}
        if t.kind in ("needle", "round_probe"):
            tool["diameter_mm"] = t.diameter_mm
        else:
            tool["radius_mm"] = t.radius_mm
        if t.kind == "needle":
            tool.update(tip_angle_deg=t.tip_angle_deg, tip_radius_mm=t.tip_radius_mm)
        tool["friction_coefficient"] = t.friction_coefficient
        if t.shaft_friction is not None:
            tool["shaft_friction"] = ({"preset": t.shaft_friction_preset} if t.shaft_friction_preset else {}) | \
                dict(t.shaft_friction)
        ld = self.loading
        loading: dict[str, Any] = {"control": ld.control, "time_s": list(ld.time_s), "value": list(ld.value),
                                   "steps": ld.steps}
        if ld.max_step_s is not None:
            loading["max_step_s"] = ld.max_step_s
        output = {"dir": self.output.dir, "track_points_mm": [list(p) for p in self.output.track_points_mm]}
        s = self.solver
        solver: dict[str, Any] = {"formulation": s.formulation, "degree": s.degree, "max_cutbacks": s.max_cutbacks}
        if s.quadrature_degree is not None:
            solver["quadrature_degree"] = s.quadrature_degree
        solver["snes"] = dict(s.snes)
        solver["contact"] = {"penalty_scale": s.contact.penalty_scale, "augmentations": s.contact.augmentations,
                             "penetration_tolerance_mm": s.contact.penetration_tolerance_mm,
                             "friction_slip_mm": s.contact.friction_slip_mm,
                             "penalty_smoothing_mm": s.contact.penalty_smoothing_mm}
        result: dict[str, Any] = {}
        if self.title:
            result["title"] = self.title
        if self.description:
            result["description"] = self.description
        result.update(geometry=geometry, material=material, tool=tool)
        if self.fracture is not None:
            fracture: dict[str, Any] = {"enabled": self.fracture.enabled}
            if self.fracture.toughness_J_m2 is not None:
                fracture["toughness_J_m2"] = self.fracture.toughness_J_m2
            if self.fracture.enabled:
                fracture.update(increment_mm=self.fracture.increment_mm,
                                release_substeps=self.fracture.release_substeps,
                                release_ratio_step=self.fracture.release_ratio_step)
            if self.fracture.channel_energy_fraction is not None:
                fracture["channel_energy_fraction"] = self.fracture.channel_energy_fraction
                geometry.pop("channel_radius_mm")  # derived from the fraction when read back
            result["fracture"] = fracture
        result.update(loading=loading, output=output, solver=solver)
        return result


# --- section parsers ---------------------------------------------------------------------------------------------

def _parse_geometry(sec: _Section) -> GeometrySpec:
    kind = sec.string("kind", required=True, choices=GEOMETRY_KINDS)
    modes = MODES_BY_KIND[kind]
    mode = sec.string("mode", modes[0])
    if mode not in modes:
        raise sec.error("mode", f"must be {' or '.join(modes)} for kind = {kind!r}", mode)
    height = sec.number("height_mm", required=True, low=0.0, low_open=True)
    if kind == "axisymmetric_block":
        for key in SLAB_ONLY_KEYS:
            sec.forbid(key, "applies to kind = 'plane_slab' only")
        radius = sec.number("radius_mm", required=True, low=0.0, low_open=True)
        channel = sec.number("channel_radius_mm", 0.0, low=0.0)
        if channel >= radius:
            raise sec.error("channel_radius_mm", f"must be smaller than radius_mm = {radius:g}", channel)
        width = thickness = None
        smallest = min(radius, height)
    else:
        for key in BLOCK_ONLY_KEYS:
            sec.forbid(key, "applies to kind = 'axisymmetric_block' only")
        radius, channel = None, 0.0
        width = sec.number("width_mm", required=True, low=0.0, low_open=True)
        thickness = sec.number("thickness_mm", required=True, low=0.0, low_open=True)
        smallest = min(width, height)
    side_condition = sec.string("side_condition", "free", choices=SIDE_CONDITIONS)
    structured = sec.boolean("structured", False)
    coarse = sec.boolean("coarse", False)
    half = sec.boolean("half", False)
    if coarse and structured:
        raise sec.error("structured", "and coarse = true are both given: coarse is the structured 10 x 10 grid", True)
    if coarse:
        sec.forbid("mesh_size_mm", "is fixed by coarse = true (Kobayashi's 10 x 10 squares): leave it out")
        mesh_size = width / KOBAYASHI_COARSE_DIVISIONS
    else:
        mesh_size = sec.number("mesh_size_mm", 2.0, low=0.0, low_open=True)
    if mesh_size > 0.5 * smallest:
        raise sec.error("mesh_size_mm", f"must be at most half the smallest side ({0.5 * smallest:g} mm)", mesh_size)
    if structured:
        for key, length in (("width_mm", width), ("height_mm", height)):
            cells = length / mesh_size
            if abs(cells - round(cells)) > 1e-6:
                raise sec.error("mesh_size_mm", f"must divide {key} = {length:g} into whole squares when "
                                "structured = true", mesh_size)
        if round(width / mesh_size) % 2:
            raise sec.error("mesh_size_mm", f"must give an even number of columns across width_mm = {width:g} when "
                            "structured = true (a node at x = 0)", mesh_size)
    if coarse or structured:
        grid = "coarse" if coarse else "structured"
        for key in ("refine_size_mm", "refine_depth_mm", "refine_band_mm"):
            sec.forbid(key, f"does not apply to the regular grid of {grid} = true")
        refine_size = refine_depth = refine_band = None
    else:
        refine_size = sec.number("refine_size_mm", 0.25 * mesh_size, low=0.0, low_open=True, high=mesh_size)
        refine_depth = sec.number("refine_depth_mm", None, low=0.0, low_open=True, high=height)
        refine_band = sec.number("refine_band_mm", None, low=0.0, low_open=True)

    center = sec.number_list("inclusion_center_mm", length=2)
    semi_axes = sec.number_list("inclusion_semi_axes_mm", length=2)
    if (center is None) != (semi_axes is None):
        given, missing = (("inclusion_center_mm", "inclusion_semi_axes_mm") if semi_axes is None
                          else ("inclusion_semi_axes_mm", "inclusion_center_mm"))
        raise sec.error(given, f"needs {missing} too", list(center if semi_axes is None else semi_axes))
    if center is not None:
        if min(semi_axes) <= 0.0:
            raise sec.error("inclusion_semi_axes_mm", "must be positive", list(semi_axes))
        (cx, cy), (a, b) = center, semi_axes
        if kind == "axisymmetric_block":
            inside, body = 0.0 <= cx and cx + a < radius, f"the block r in [0, {radius:g}]"
        else:
            inside, body = abs(cx) + a < 0.5 * width, f"the slab x in [{-0.5 * width:g}, {0.5 * width:g}]"
        if not inside or cy - b <= 0.0 or cy + b >= height:
            raise sec.error("inclusion_center_mm", f"with semi-axes {list(semi_axes)} puts the inclusion outside "
                            f"{body}, y in [0, {height:g}]", list(center))
        if kind == "axisymmetric_block":
            if cx != 0.0 and cx - a <= channel:
                raise sec.error("inclusion_center_mm", f"with semi-axes {list(semi_axes)} must be centred on the "
                                f"axis (x = 0: a spheroid) or lie in x - a > channel_radius_mm = {channel:g} (a ring)",
                                list(center))
            if cx == 0.0 and a <= channel:
                raise sec.error("inclusion_semi_axes_mm", f"puts the spheroid inside the channel (channel_radius_mm "
                                f"= {channel:g})", list(semi_axes))
            path_bottom = height - (refine_depth if refine_depth is not None else height)
            if cx == 0.0 and refine_size is not None and cy + b > path_bottom:
                raise sec.error("inclusion_center_mm", f"with semi-axes {list(semi_axes)} reaches the refined needle "
                                f"path (y > {path_bottom:g} mm): set refine_depth_mm above the inclusion",
                                list(center))
    sec.finish()
    return GeometrySpec(kind=kind, mode=mode, height_mm=height, mesh_size_mm=mesh_size, refine_size_mm=refine_size,
                        radius_mm=radius, width_mm=width, thickness_mm=thickness, structured=structured,
                        coarse=coarse, half=half, refine_depth_mm=refine_depth, refine_band_mm=refine_band,
                        channel_radius_mm=channel, inclusion_center_mm=center, inclusion_semi_axes_mm=semi_axes,
                        side_condition=side_condition)


def _parse_material(sec: _Section, geometry: GeometrySpec) -> MaterialSpec:
    source = sec.source
    preset = sec.string("preset")
    model = sec.string("model", choices=tuple(_presets.MODELS))
    preset_prony = None
    if preset is not None:
        if preset not in _presets.PRESETS:
            hint = _suggest(preset, _presets.PRESETS)
            raise sec.error("preset", f"is not a known preset{hint}; known presets: {', '.join(_presets.PRESETS)}",
                            preset)
        preset_model, parameters, preset_prony = _presets.preset_parameters(preset)
        if model is not None and model != preset_model:
            raise sec.error("model", f"contradicts preset {preset!r}, which is a {preset_model}", model)
        model = preset_model
        viscous = sec.boolean("viscous", True)
    else:
        if model is None:
            raise sec.error("model", f"is required (one of {', '.join(_presets.MODELS)}) unless a preset is given",
                            show_value=False)
        sec.forbid("viscous", "applies to presets only (give [material.prony] for a viscous law)")
        parameters, viscous = {}, False

    ratio = sec.number("inclusion_stiffness_ratio", 1e-3, low=0.0, low_open=True, high=1.0)
    if sec.has("inclusion_stiffness_ratio") and not geometry.has_inclusion:
        raise sec.error("inclusion_stiffness_ratio", "has no effect: [geometry] has no inclusion",
                        sec.data["inclusion_stiffness_ratio"])

    prony_table = sec.table("prony")
    prony = None
    if prony_table is not None:
        psec = _Section(source, "material.prony", prony_table, PRONY_KEYS)
        alpha = psec.number_list("alpha", required=True, min_length=1)
        tau_s = psec.number_list("tau_s", required=True, min_length=1)
        psec.finish()
        if len(alpha) != len(tau_s):
            raise psec.error("tau_s", f"must have as many values as alpha ({len(alpha)})", list(tau_s))
        if preset is not None and not viscous:
            raise sec.error("viscous", "is false but [material.prony] is given", False)
        prony = {"alpha": alpha, "tau_s": tau_s}
    elif preset_prony is not None and viscous:
        prony = {"alpha": tuple(preset_prony["alpha"]), "tau_s": tuple(preset_prony["tau_s"])}

    law_class = _presets.MODELS[model]
    if prony is not None and not issubclass(law_class, ElasticLaw):
        raise ScenarioError(f"{source}: [material.prony] applies to the elastic laws, not model = {model!r}, "
                            f"got {_show(dict(prony_table or preset_prony))}")

    options_table = sec.table("options") or {}
    allowed_options = law_class.option_names()
    for key, value in options_table.items():
        if key not in allowed_options:
            known = ", ".join(sorted(allowed_options)) or "none"
            raise ScenarioError(f"{source}: [material.options] {key} is not an option of model {model!r} "
                                f"(options: {known}), got {_show(value)}")
        if not isinstance(value, (str, int, float, bool)):
            raise ScenarioError(f"{source}: [material.options] {key} must be a string, number or boolean, "
                                f"got {_show(value)}")

    known_parameters = {p.name: p for p in law_class.parameters}
    reserved = set(MATERIAL_KEYS)
    parameters = dict(parameters)
    for key, value in sec.data.items():
        if key in reserved:
            continue
        sec.used.add(key)
        if key not in known_parameters:
            hint = _suggest(key, list(known_parameters) + list(MATERIAL_KEYS))
            raise sec.error(key, f"is not a parameter of model {model!r}{hint}; its parameters: "
                            f"{', '.join(known_parameters)}", value)
        if not _is_number(value):
            raise sec.error(key, "must be a number", value)
        parameters[key] = float(value)
    for name, parameter in known_parameters.items():
        if name not in parameters:
            if parameter.default is None:
                raise sec.error(name, f"is required by model {model!r} ({parameter.description})", show_value=False)
            parameters[name] = float(parameter.default)
        try:
            parameter.check(model, parameters[name])
        except (TypeError, ValueError):
            lo = "[" if parameter.low_inclusive else "("
            hi = "]" if parameter.high_inclusive else ")"
            raise sec.error(name, f"must lie in {lo}{parameter.low:g}, {parameter.high:g}{hi} "
                            f"({parameter.description})", parameters[name]) from None
    sec.finish()

    spec = MaterialSpec(model=model, parameters=types.MappingProxyType(parameters),
                        prony=None if prony is None else types.MappingProxyType(prony), preset=preset,
                        options=types.MappingProxyType(dict(options_table)), inclusion_stiffness_ratio=ratio)
    try:  # the law's own checks on these numbers (MooneyRivlin5's C10 + C01 > 0, Prony's sum(alpha) < 1, ...)
        law_class.check_options(**options_table)
        law_class.check_values(parameters)
        if prony is not None:
            checked_series(prony["alpha"], prony["tau_s"])
    except (TypeError, ValueError) as error:
        message = str(error)
        option = next((key for key in options_table if f" {key} " in f" {message} "), None)
        if message.startswith("prony: "):
            where, message, values = "[material.prony]", message[len("prony: "):], prony
        elif option is not None:
            where, values = f"[material.options] {option}", options_table[option]
        else:
            where, values = "[material]", parameters
        raise ScenarioError(f"{source}: {where} {message}, got {_show(values)}") from None
    return spec


def _parse_tool(sec: _Section, geometry: GeometrySpec) -> ToolSpec:
    kind = sec.string("kind", required=True, choices=TOOL_KINDS)
    radius = sec.number("radius_mm", low=0.0, low_open=True)
    diameter = sec.number("diameter_mm", low=0.0, low_open=True)
    if radius is not None and diameter is not None:
        raise sec.error("diameter_mm", "and radius_mm are both given: give one", diameter)
    if radius is None and diameter is None:
        what = "a needle needs diameter_mm" if kind == "needle" else f"a {kind} needs radius_mm or diameter_mm"
        raise sec.error(None, f"{what} (kind = {kind!r})", show_value=False)
    radius = radius if radius is not None else 0.5 * diameter
    if radius <= geometry.channel_radius_mm:
        key = "radius_mm" if sec.has("radius_mm") else "diameter_mm"
        raise sec.error(key, f"makes the tool (radius {radius:g} mm) no wider than the pre-cut channel "
                        f"([geometry] channel_radius_mm = {geometry.channel_radius_mm:g})", sec.data[key])
    half = geometry.lateral_half_size_mm
    if radius >= half:
        key = "radius_mm" if sec.has("radius_mm") else "diameter_mm"
        raise sec.error(key, f"makes the tool (radius {radius:g} mm) as wide as the geometry (lateral half size "
                        f"{half:g} mm)", sec.data[key])
    if kind == "needle":
        default_angle = _lookup(GOKGOL_TIP_ANGLE_DEG, 2.0 * radius)
        if not sec.has("tip_angle_deg") and default_angle is None:
            raise sec.error("tip_angle_deg", f"is required for a needle of diameter {2 * radius:g} mm (Gokgol's "
                            "angles are for 2, 3, 4 and 5 mm)", show_value=False)
        tip_angle = sec.number("tip_angle_deg", default_angle, low=0.0, high=180.0, low_open=True, high_open=True)
        tip_radius = sec.number("tip_radius_mm", 0.0, low=0.0, high=radius, high_open=True)
    else:
        for key in ("tip_angle_deg", "tip_radius_mm"):
            sec.forbid(key, f"applies to needles only, not kind = {kind!r}")
        tip_angle, tip_radius = None, 0.0
    friction = sec.number("friction_coefficient", 0.0, low=0.0)
    if kind in ("flat_punch", "smooth_punch") and friction != 0.0:
        reason = "is bonded to the tissue" if kind == "flat_punch" else "lets the tissue slide freely"
        raise sec.error("friction_coefficient", f"must be 0: the {kind} {reason} (no contact)", friction)
    shaft, preset = _parse_shaft_friction(sec, kind, friction)
    sec.finish()
    return ToolSpec(kind=kind, radius_mm=radius, tip_angle_deg=tip_angle, friction_coefficient=friction,
                    tip_radius_mm=tip_radius, shaft_friction=shaft, shaft_friction_preset=preset)


def _parse_shaft_friction(tool: _Section, kind: str, friction: float):
    """([tool.shaft_friction]'s Karnopp parameters or None, its preset or None)."""
    data = tool.table("shaft_friction")
    if data is None:
        return None, None
    sec = _Section(tool.source, "tool.shaft_friction", data, ("preset", *SHAFT_FRICTION_SIGNS))
    if kind != "needle":
        raise sec.error(None, f"applies to needles only, not [tool] kind = {kind!r}", dict(data))
    if friction != 0.0:
        raise tool.error("friction_coefficient", "must be 0 with [tool.shaft_friction]: Okamura's shaft friction "
                         "replaces Coulomb friction on the crack faces (both would count it twice)", friction)
    preset = sec.string("preset", choices=tuple(SHAFT_FRICTION_PRESETS))
    defaults = SHAFT_FRICTION_PRESETS.get(preset, {"half_band_mm_s": OKAMURA_KARNOPP_BOVINE_LIVER["half_band_mm_s"]})
    values = {}
    for key, sign in SHAFT_FRICTION_SIGNS.items():
        if key == "half_band_mm_s":
            value = sec.number(key, defaults.get(key), low=0.0, low_open=True)
        elif sign > 0:
            value = sec.number(key, defaults.get(key), low=0.0)
        else:
            value = sec.number(key, defaults.get(key), high=0.0)
        if value is None:
            raise sec.error(key, "is required without a preset (or give preset = "
                            f"{', '.join(map(repr, SHAFT_FRICTION_PRESETS))})", show_value=False)
        values[key] = value
    sec.finish()
    return types.MappingProxyType(values), preset


def _parse_fracture(source: str, data, tool: ToolSpec, geometry: GeometrySpec) -> FractureSpec | None:
    if tool.kind != "needle":
        if data is not None:
            raise ScenarioError(f"{source}: [fracture] applies to needles only, not [tool] kind = {tool.kind!r}, "
                                f"got {_show(data)}")
        return None
    sec = _Section(source, "fracture", data if data is not None else {}, FRACTURE_KEYS)
    enabled = sec.boolean("enabled", True)
    toughness = sec.number("toughness_J_m2", low=0.0, low_open=True)
    if not enabled and toughness is not None:
        raise sec.error("toughness_J_m2", "has no effect with enabled = false", toughness)
    if enabled and toughness is None:
        toughness = _lookup(GOKGOL_TOUGHNESS_J_M2, tool.diameter_mm)
        if toughness is None:
            raise sec.error("toughness_J_m2", f"is required for a needle of diameter {tool.diameter_mm:g} mm (Gokgol "
                            "Table 2 has 2, 3, 4 and 5 mm)", show_value=False)
    increment = sec.number("increment_mm", low=0.0, low_open=True)
    defaults = FractureSpec()
    release_substeps = sec.integer("release_substeps", defaults.release_substeps, low=1)
    release_ratio_step = sec.number("release_ratio_step", defaults.release_ratio_step, low=0.0, low_open=True)
    if not enabled:
        for key in ("release_substeps", "release_ratio_step"):
            sec.forbid(key, "has no effect with enabled = false")
    fraction = sec.number("channel_energy_fraction", low=0.0, high=1.0, low_open=True, high_open=True)
    if fraction is not None:
        if geometry.kind != "axisymmetric_block" or not enabled:
            raise sec.error("channel_energy_fraction", "applies to a crack in an axisymmetric_block (the axis "
                            "channel's radius)", fraction)
        if geometry.channel_radius_mm > 0.0:
            raise sec.error("channel_energy_fraction", "and [geometry] channel_radius_mm are both given: give one "
                            f"(channel_radius_mm = {geometry.channel_radius_mm:g})", fraction)
    sec.finish()
    return FractureSpec(enabled=enabled, toughness_J_m2=toughness,
                        increment_mm=defaults.increment_mm if increment is None else increment,
                        release_substeps=release_substeps, release_ratio_step=release_ratio_step,
                        channel_energy_fraction=fraction)


def _parse_loading(sec: _Section, geometry: GeometrySpec) -> LoadingSpec:
    control = sec.string("control", "displacement", choices=CONTROLS)
    time_s = sec.number_list("time_s", required=True, min_length=2)
    value = sec.number_list("value", required=True)
    if time_s[0] != 0.0:
        raise sec.error("time_s", "must start at 0", list(time_s))
    if any(b <= a for a, b in zip(time_s, time_s[1:])):
        raise sec.error("time_s", "must increase", _as_written(sec.data["time_s"]))
    if len(value) != len(time_s):
        raise sec.error("value", f"must have as many values as time_s ({len(time_s)})", _as_written(sec.data["value"]))
    if value[0] != 0.0:
        raise sec.error("value", "must start at 0 (the simulation starts from the undeformed state)",
                        _as_written(sec.data["value"]))
    if control == "displacement" and max(value) >= geometry.height_mm:
        raise sec.error("value", f"reaches {max(value):g} mm, through the whole height {geometry.height_mm:g} mm",
                        _as_written(sec.data["value"]))
    steps = sec.integer("steps", 50, low=1)
    max_step = sec.number("max_step_s", low=0.0, low_open=True)
    sec.finish()
    return LoadingSpec(control=control, time_s=time_s, value=value, steps=steps, max_step_s=max_step)


def _channel_from_energy_fraction(source: str, geometry: GeometrySpec, material: MaterialSpec, tool: ToolSpec,
                                  fracture: FractureSpec) -> GeometrySpec:
    """[geometry] with channel_radius_mm = the r0 whose opening to the needle stores ``channel_energy_fraction`` of
    J pi d per mm, for the scenario's own law (its instantaneous elastic part) and toughness."""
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


def _as_written(value):
    return list(value) if isinstance(value, (list, tuple)) else value


def _parse_output(sec: _Section, geometry: GeometrySpec, default_stem: str) -> OutputSpec:
    directory = sec.string("dir", f"results/{default_stem}")
    if not directory:
        raise sec.error("dir", "must not be empty", directory)
    points = sec.raw("track_points_mm", [])
    ok = isinstance(points, (list, tuple)) and all(
        isinstance(p, (list, tuple)) and len(p) == 2 and all(_is_number(c) and math.isfinite(c) for c in p)
        for p in points)
    if not ok:
        raise sec.error("track_points_mm", "must be a list of [x, y] pairs of numbers", points)
    tracked = tuple((float(x), float(y)) for x, y in points)
    lo, hi = geometry.x_range_mm
    for i, point in enumerate(tracked):
        if not geometry.contains(point):
            raise sec.error(f"track_points_mm[{i}]", f"lies outside the geometry (x in [{lo:g}, {hi:g}], y in "
                            f"[0, {geometry.height_mm:g}])", list(points[i]))
    sec.finish()
    return OutputSpec(dir=directory, track_points_mm=tracked)


def _parse_solver(sec: _Section, material: MaterialSpec) -> SolverSpec:
    formulation = sec.string("formulation", "displacement", choices=FORMULATIONS)
    degree = sec.integer("degree", 2, low=1)
    if formulation == "mixed":
        if degree < 2:
            raise sec.error("degree", "must be at least 2 for formulation = 'mixed' (Taylor-Hood)", degree)
        if not material.has_isochoric_split:
            raise sec.error("formulation", f"'mixed' needs a law with an isochoric/volumetric split; model "
                            f"{material.model!r}" + (" with a Prony series" if material.viscous else "")
                            + " has none", formulation)
    quadrature = sec.integer("quadrature_degree", None, low=1)
    max_cutbacks = sec.integer("max_cutbacks", 6, low=0)

    snes = dict(sec.table("snes") or {})
    for key, value in snes.items():
        if key.startswith("-"):
            raise ScenarioError(f"{sec.source}: [solver.snes] {key} must be given without the leading '-' "
                                f"({key.lstrip('-')}), got {_show(value)}")
        if not key.replace("_", "").isalnum() or not key[0].isalpha():
            raise ScenarioError(f"{sec.source}: [solver.snes] {key!r} is not a PETSc option name, got {_show(value)}")
        if not isinstance(value, (str, int, float, bool)):
            raise ScenarioError(f"{sec.source}: [solver.snes] {key} must be a string, number or boolean, "
                                f"got {_show(value)}")

    contact_table = sec.table("contact")
    csec = _Section(sec.source, "solver.contact", contact_table or {}, CONTACT_KEYS)
    defaults = ContactSpec()
    contact = ContactSpec(
        penalty_scale=csec.number("penalty_scale", defaults.penalty_scale, low=0.0, low_open=True),
        augmentations=csec.integer("augmentations", defaults.augmentations, low=0),
        penetration_tolerance_mm=csec.number("penetration_tolerance_mm", defaults.penetration_tolerance_mm,
                                             low=0.0, low_open=True),
        friction_slip_mm=csec.number("friction_slip_mm", defaults.friction_slip_mm, low=0.0, low_open=True),
        penalty_smoothing_mm=csec.number("penalty_smoothing_mm", defaults.penalty_smoothing_mm, low=0.0))
    csec.finish()
    sec.finish()
    return SolverSpec(formulation=formulation, degree=degree, quadrature_degree=quadrature, max_cutbacks=max_cutbacks,
                      snes=types.MappingProxyType(snes), contact=contact)
