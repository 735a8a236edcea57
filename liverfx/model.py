"""The forward model as a function: build once, evaluate many times with new parameters, with sensitivities.

::

    model = liverfx.prepare(Scenario.from_toml("demos/mooney_rivlin_smooth_punch.toml"))
    history = model.evaluate()                                   # meshes, compiles and solves: the first time
    history = model.evaluate({"material.C10_Pa": 500.0})         # a new number in a Constant: solves only
    history = model.evaluate(sensitivities=["C10_Pa", "C01_Pa"]) # and dF/dp at every output step
    history.force_N, history.sensitivity("C10_Pa")

A :class:`Model` owns one :class:`~liverfx.drivers.run.PreparedRun` (mesh, spaces, compiled forms, SNES) and keeps
it. Every parameter a fit changes (the law's parameters, the Prony arms, friction, penalty and slip scales, the
toughness) is held in a ``fem.Constant`` or a Python float of the driver, so :meth:`Model.set_parameters` compiles
nothing and meshes nothing. The tool's size and angle and a plane model's thickness are Constants
too. What shapes the mesh (``geometry.*`` sizes, the channel radius, a flat punch's radius) is listed with
``needs_rebuild``; changing one builds the model again from the changed scenario, and so does a needle's tip
that becomes rounded or sharp (the distance's form changes).

Every change is first applied to the scenario (:meth:`~liverfx.scenario.Scenario.with_changes`), which checks
it exactly as a file is checked, so the model and the scenario it reports never disagree. :meth:`Model.reset`
puts fields, internal variables, the crack, the energy ledger and the release bookkeeping back to the start:
an evaluation is bit-identical to one of a freshly built model with the same values.

Sensitivities of the response (the force; the displacement under force control) with respect to parameters:

- ``direct``: punches on a law without internal variables. At every converged step K du/dp = -dR/dp with the
  converged Jacobian K, dR/dp from ``ufl.diff`` of the residual with respect to the parameter's
  ``ufl.variable``, and dF/dp = dRf/dp + dRf/du du/dp.
- ``central differences`` otherwise (viscous and fractional laws, contact and crack): two more evaluations per
  parameter at p (1 +- ``relative_step``); ``one-sided differences`` for a parameter at a bound of its range
  (a friction coefficient of 0); ``forward differences`` (one more evaluation per parameter) when asked for
  (``evaluate(..., differences="forward")``, what the discrepancy workflow's many refits use). An insertion's release decisions are discrete: from the first output
  step where the perturbed runs released other nodes than the base run, the sensitivity is undefined (NaN) and
  :attr:`History.sensitivity_undefined_from_s` says from when.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import Iterable, Mapping

import dolfinx.fem
import numpy as np
import ufl
from mpi4py import MPI

from liverfx.forms import compile_form
from liverfx.materials.cellwise import CellwiseLaw
from liverfx.materials.inclusion import SoftInclusion
from liverfx.materials.prony import Prony
from liverfx.drivers.run import RebuildNeeded, prepare_run
from liverfx.scenario import SHAFT_FRICTION_SIGNS, Scenario, ScenarioError

#: Relative step of the central differences (well above the Newton tolerance's effect on the force).
RELATIVE_STEP = 1e-4

_UNIT_SUFFIXES = (("_J_m2", "J/m^2"), ("_N_mm3", "N/mm^3"), ("_Ns_mm2", "N s/mm^2"), ("_N_mm", "N/mm"),
                  ("_mm_s", "mm/s"), ("_Pa", "Pa"), ("_mm", "mm"), ("_deg", "deg"), ("_s", "s"))
#: Scenario keys that shape the mesh: a change rebuilds the model (and a flat punch's radius, a mesh vertex).
_MESH_KEYS = ("height_mm", "radius_mm", "width_mm", "mesh_size_mm", "refine_size_mm", "refine_depth_mm",
              "refine_band_mm", "channel_radius_mm")
#: The tool's size and shape: Constants of the contact forms, numbers of the punch drivers.
_TOOL_KEYS = ("radius_mm", "diameter_mm", "tip_angle_deg", "tip_radius_mm")


def matching_paths(name: str, paths) -> list[str]:
    """The paths ``name`` stands for: itself if it is one, else those whose last part is ``name`` (a bare name)."""
    paths = list(paths)
    return [name] if name in paths else [path for path in paths if path.rsplit(".", 1)[-1] == name]


def unit_of(name: str) -> str:
    """The unit a liverfx name carries (``C10_Pa`` -> Pa, ``alpha`` -> 1)."""
    for suffix, unit in _UNIT_SUFFIXES:
        if name.endswith(suffix):
            return unit
    return "1"


@dataclass(frozen=True)
class ModelParameter:
    """One parameter of a prepared model: its scenario key path, unit, value, bounds and where it comes from."""

    path: str
    value: float
    description: str
    low: float = -math.inf
    high: float = math.inf
    source: str = "scenario"
    needs_rebuild: bool = False
    #: a fit may take the logarithm of a positive value with a lower bound >= 0 (a modulus, a time); False for a
    #: position such as the contact onset, whose natural value may be the bound itself
    log_scalable: bool = True
    #: the size below which a finite-difference step does not shrink with the value (0: the value's own size,
    #: 1 at 0), for a value that may be near 0
    difference_scale: float = 0.0
    #: the value enters only after the solve (a force added to the tool's, such as a shaft friction): a run that
    #: differs from the last one in such values alone takes the last solution again instead of solving
    acts_after_solve: bool = False

    @property
    def name(self) -> str:
        return self.path.rsplit(".", 1)[-1]

    @property
    def unit(self) -> str:
        return unit_of(re.sub(r"\[\d+\]$", "", self.name))


@dataclass
class History:
    """What one evaluation gives: the rows of history.csv and, if asked for, the response's sensitivities."""

    columns: list[str]
    rows: list[dict]
    parameters: dict
    #: the column the sensitivities are of: ``force_N`` (displacement control) or ``displacement_mm`` (force)
    response: str = "force_N"
    sensitivities: dict[str, np.ndarray] = field(default_factory=dict)
    sensitivity_method: str | None = None
    #: path -> first output time (s) from which the sensitivity is undefined (a release decision changed)
    sensitivity_undefined_from_s: dict[str, float] = field(default_factory=dict)

    def column(self, name: str) -> np.ndarray:
        if self.rows and name not in self.rows[0]:
            raise KeyError(f"history has no column {name!r}; columns: {', '.join(self.columns)}")
        return np.array([row[name] for row in self.rows], dtype=float)

    @property
    def time_s(self) -> np.ndarray:
        return self.column("time_s")

    @property
    def displacement_mm(self) -> np.ndarray:
        return self.column("displacement_mm")

    @property
    def force_N(self) -> np.ndarray:
        return self.column("force_N")

    @property
    def crack_length_mm(self) -> np.ndarray:
        return self.column("crack_length_mm")

    def sensitivity(self, path: str) -> np.ndarray:
        """d(response)/dp at each output step for parameter ``path`` (a full path or the bare name it was asked
        for with)."""
        matches = matching_paths(path, self.sensitivities)
        if len(matches) == 1:
            return self.sensitivities[matches[0]]
        raise KeyError(f"no sensitivity {path!r} in this history; it has {sorted(self.sensitivities)}")


def _parts(law):
    """(elastic law, Prony or None) of a tissue law (inside its soft inclusion, if any)."""
    if isinstance(law, SoftInclusion):
        law = law.tissue
    if isinstance(law, Prony):
        return law.base, law
    return law, None


class Model:
    """A scenario prepared once and evaluated many times (see the module docstring)."""

    def __init__(self, scenario: Scenario, *, comm=MPI.COMM_WORLD):
        self.comm = comm
        #: solves of the whole load history so far (an evaluation with finite differences makes several)
        self.forward_runs = 0
        #: {path: why}: values derived once from the starting scenario and held while parameters change (a fit
        #: report says so); a value set by name is no longer held
        self.held: dict[str, str] = {}
        self._build(scenario)

    def _build(self, scenario: Scenario) -> None:
        fracture = scenario.fracture
        if fracture is not None and fracture.channel_energy_fraction is not None:
            # r0 shapes the mesh: evaluated once here and held, so that new material values or a new J do not
            # move it (set geometry.channel_radius_mm to change it)
            r0 = scenario.geometry.channel_radius_mm
            self.held["geometry.channel_radius_mm"] = (
                f"{r0:.6g} mm, derived from fracture.channel_energy_fraction = {fracture.channel_energy_fraction:g} "
                "at the starting values and held (it shapes the mesh): new material values or a new J do not move "
                "it, so the fitted model's channel stores another fraction of the fracture energy")
            scenario = scenario.with_changes({"fracture.channel_energy_fraction": None,
                                              "geometry.channel_radius_mm": r0})
        self.scenario = scenario
        self.prepared = prepare_run(scenario, comm=self.comm)
        self._sensitivity_forms: dict = {}
        self._parameters = self._declare()
        #: (the solved values, the rows before the after-solve terms) of the last run, when there are such terms
        self._last_solve = None

    # -- what can change --------------------------------------------------------------------------------------
    def _law_parts(self):
        law = self.prepared.law
        if isinstance(law, CellwiseLaw):
            return _parts(law.outer), _parts(law.inner)
        return _parts(law), None

    @property
    def _contact(self):
        return getattr(self.prepared.driver, "insertion", None)

    def _declare(self) -> dict[str, ModelParameter]:
        s = self.scenario
        m = s.material
        source = f"preset {m.preset}" if m.preset else "scenario"
        (elastic, prony), _ = self._law_parts()
        declared: dict[str, ModelParameter] = {}

        def add(path, value, description, low=-math.inf, high=math.inf, src="scenario", rebuild=False, log=True,
                difference_scale=0.0, after_solve=False):
            declared[path] = ModelParameter(path, value, description, low, high, src, rebuild, log, difference_scale,
                                            after_solve)

        for p in type(elastic).parameters:
            add(f"material.{p.name}", float(elastic.values[p.name]), p.description, p.low, p.high, source)
        if prony is not None:
            for j, (alpha, tau) in enumerate(zip(prony.alpha, prony.tau_s)):
                add(f"material.prony.alpha[{j}]", alpha, f"relative modulus of Prony arm {j}", 0.0, 1.0, source)
                add(f"material.prony.tau_s[{j}]", tau, f"time constant of Prony arm {j}", 0.0, math.inf, source)
        soft = self.prepared.law if isinstance(self.prepared.law, SoftInclusion) else None
        if soft is not None:
            # the centre stays inside the geometry, as the scenario requires of it (a fit moves it)
            inside = {"x_mm": s.geometry.x_range_mm, "y_mm": (0.0, s.geometry.height_mm)}
            for p in type(soft).parameters:
                low, high = inside.get(p.name, (p.low, p.high))
                add(f"material.soft_inclusion.{p.name}", float(soft.values[p.name]), p.description, low, high,
                    log=p.name not in inside)
        if s.geometry.has_inclusion:
            add("material.inclusion_stiffness_ratio", m.inclusion_stiffness_ratio,
                "inclusion stiffness / tissue stiffness", 0.0, 1.0)
        if self._contact is not None:
            add("tool.friction_coefficient", s.tool.friction_coefficient, "Coulomb friction coefficient", 0.0)
            c = s.solver.contact
            if not s.has_cohesive_crack:  # a cohesive path's penalty follows its law (fracture.contact_stiffness_ratio)
                add("solver.contact.penalty_scale", c.penalty_scale,
                    "penalty stiffness x smallest cell / initial shear modulus", 0.0)
            add("solver.contact.friction_slip_mm", c.friction_slip_mm, "regularisation slip of the friction", 0.0)
            if s.tool.shaft_friction is not None:
                for key, value in s.tool.shaft_friction.items():
                    low, high = (0.0, math.inf) if SHAFT_FRICTION_SIGNS[key] > 0 else (-math.inf, 0.0)
                    add(f"tool.shaft_friction.{key}", value, "Okamura's Karnopp shaft friction (eq. 4)", low, high,
                        s.tool.shaft_friction_preset or "scenario", after_solve=True)
        if s.has_crack:
            add("fracture.toughness_J_m2", s.fracture.toughness_J_m2, "fracture toughness J", 0.0)
        if s.has_cohesive_crack:
            add("fracture.critical_opening_mm", s.fracture.critical_opening_mm, "the cohesive face's opening at "
                "which it is cut (its strength 2 G / this sets the first rupture's force)", 0.0)
            add("fracture.contact_stiffness_ratio", s.fracture.contact_stiffness_ratio,
                "contact penalty / the cohesive law's initial stiffness", 0.0)
        if s.loading.control == "displacement":
            add("loading.onset_mm", s.loading.onset_mm, "programmed displacement at which the tool meets the "
                "tissue (the contact onset of a record that starts in the air)", 0.0, max(s.loading.value), log=False,
                difference_scale=max(s.loading.value))
        written = s.to_dict()  # the keys a scenario of this kind has, as a file would hold them

        def numbers(section, keys):
            for key in keys:
                value = written[section].get(key)
                if isinstance(value, (int, float)) and not isinstance(value, bool):
                    yield key, float(value)

        for key, value in numbers("geometry", _MESH_KEYS):
            add(f"geometry.{key}", value, "shapes the mesh: a change rebuilds the model", 0.0, rebuild=True)
        if s.geometry.kind == "plane_slab":
            add("geometry.thickness_mm", s.geometry.thickness_mm, "out-of-plane thickness of the plane model", 0.0)
        flat_punch = s.tool.kind == "flat_punch"
        for key, value in numbers("tool", _TOOL_KEYS):
            add(f"tool.{key}", value, "the punch's edge is a mesh vertex: a change rebuilds the model" if flat_punch
                else "the tool's size or shape", 0.0, rebuild=flat_punch)
        return declared

    @property
    def parameters(self) -> list[ModelParameter]:
        """Every parameter, with its current value."""
        return list(self._parameters.values())

    @property
    def values(self) -> dict[str, float]:
        return {path: p.value for path, p in self._parameters.items()}

    def resolve(self, name: str) -> str:
        """The full path of ``name``: a full path, or a bare name (``C10_Pa``, ``alpha[0]``) if it is unique."""
        matches = matching_paths(name, self._parameters)
        if len(matches) == 1:
            return matches[0]
        known = ", ".join(self._parameters)
        if matches:
            raise KeyError(f"parameter name {name!r} is ambiguous ({', '.join(matches)}): give the full path")
        raise KeyError(f"{self.scenario.source}: {name!r} is not a parameter of this model; parameters: {known}")

    def _scenario_changes(self, values: Mapping[str, object]) -> tuple[dict, bool]:
        """Scenario key-path changes of ``values`` (arm entries folded into lists), and whether one needs a
        rebuild."""
        changes: dict[str, object] = {}
        rebuild = False
        prony = self.scenario.material.prony
        arms = {key: list(prony[key]) for key in ("alpha", "tau_s")} if prony is not None else {}
        for name, value in values.items():
            whole = {"alpha": "material.prony.alpha", "tau_s": "material.prony.tau_s"}.get(name, name)
            if whole in ("material.prony.alpha", "material.prony.tau_s") and prony is not None:
                arms[whole.rsplit(".", 1)[-1]] = [float(v) for v in value]
                continue
            path = self.resolve(name)
            parameter = self._parameters[path]
            arm = re.fullmatch(r"material\.prony\.(alpha|tau_s)\[(\d+)\]", path)
            if arm:
                arms[arm.group(1)][int(arm.group(2))] = value
                continue
            changes[path] = value
            rebuild = rebuild or parameter.needs_rebuild
        if prony is not None:
            for key, listed in arms.items():
                if list(listed) != list(prony[key]):
                    changes[f"material.prony.{key}"] = listed
        return changes, rebuild

    def set_parameters(self, values: Mapping[str, object]) -> None:
        """New values by path or unique bare name, checked as a scenario file is checked (a ScenarioError names
        the key and value; nothing changes then). No compilation and no meshing unless an entry needs a rebuild."""
        if not values:
            return
        changes, rebuild = self._scenario_changes(values)
        scenario = self.scenario.with_changes(changes)  # raises ScenarioError before anything changes
        if rebuild:
            self._build(scenario)
        else:
            try:
                self._apply(scenario)
            except RebuildNeeded:
                self._build(scenario)
            except ScenarioError:
                self._apply(self.scenario)  # what the prepared model cannot take leaves it as it was
                raise
            else:
                self.scenario = scenario
                self._parameters = self._declare()
        for path in changes:  # set by name now, no longer a held derived value
            self.held.pop(path, None)

    def _apply(self, s: Scenario) -> None:
        """Push the scenario's values into the live Constants and driver floats."""
        m = s.material
        (elastic, prony), inclusion = self._law_parts()
        elastic.set_values(**dict(m.parameters))
        if prony is not None:
            prony.set_values(alpha=m.prony["alpha"], tau_s=m.prony["tau_s"])
        if m.soft_inclusion is not None:
            self.prepared.law.set_values(**m.soft_inclusion.law_values(s.geometry))
        if inclusion is not None:
            inner = m.inclusion()
            inclusion[0].set_values(**dict(inner.parameters))
            if inclusion[1] is not None:
                inclusion[1].set_values(alpha=inner.prony["alpha"], tau_s=inner.prony["tau_s"])
        self.prepared.update(s)  # the tool, thickness, contact and crack values (after the law: the penalty
        # follows its shear modulus)

    # -- running ------------------------------------------------------------------------------------------------
    def reset(self) -> None:
        """Fields, internal variables, tool, crack, energy ledger and release bookkeeping back to the start."""
        prepared = self.prepared
        problem = prepared.problem
        problem.unknown.x.array[:] = 0.0
        for function in problem.store.fields:
            function.x.array[:] = 0.0
        driver = prepared.driver
        if self._contact is not None:
            self._contact.reset()
        else:
            driver.stepper.reset()
            driver.update_loads(0.0)
        prepared.rows = []

    @property
    def response(self) -> str:
        return "displacement_mm" if self.scenario.loading.control == "force" else "force_N"

    def _run(self, *callbacks, reuse: bool = False) -> list[dict]:
        """The rows of a run from the start. ``reuse``: when only values that act after the solve changed since
        the last run (:attr:`ModelParameter.acts_after_solve`), its solution with the new terms, without a solve
        (the callbacks then see the rows only, not a solved state)."""
        after = {p for p, parameter in self._parameters.items() if parameter.acts_after_solve}
        solved = {p: v for p, v in self.values.items() if p not in after}

        def progress(row):
            for callback in callbacks:
                if callback is not None:
                    callback(row)

        if reuse and after and self._last_solve is not None and self._last_solve[0] == solved:
            rows = self.prepared.driver.after_solve(self._last_solve[1])
            self.prepared.rows = rows
            for row in rows:
                progress(row)
            return [dict(row) for row in rows]
        self.reset()
        self.forward_runs += 1
        self.prepared.run(progress)
        rows = [dict(row) for row in self.prepared.rows]
        self._last_solve = (solved, self.prepared.driver.before_after_solve(rows)) if after else None
        return rows

    def evaluate(self, values: Mapping[str, object] | None = None, *, sensitivities: Iterable[str] = (),
                 relative_step: float = RELATIVE_STEP, differences: str = "central", progress=None,
                 tasks_comm=None, base: History | None = None) -> History:
        """Run the load history from the start (after :meth:`set_parameters` with ``values``) and return its
        :class:`History`; with ``sensitivities`` (paths or bare names) also d(response)/dp per output step.
        Where those are finite differences, ``differences="forward"`` takes one perturbed run per parameter
        instead of two (an error of the order of ``relative_step``, enough for a Gauss-Newton step), and
        ``tasks_comm`` shares their runs out over its ranks, each holding a model of its own (prepared on
        ``MPI.COMM_SELF``): every rank gets every column, the numbers one rank alone computes. ``base``: a
        history this model gave at the same values (a fit's residual at the point where it now wants the
        Jacobian); finite differences then take it as their unperturbed run instead of repeating it.
        ``progress(row)`` is called after each output step of the evaluation itself (not of the perturbed ones)."""
        if differences not in ("central", "forward"):
            raise ValueError(f"evaluate: differences must be 'central' or 'forward', got {differences!r}")
        if values:
            self.set_parameters(values)
        paths = [self.resolve(name) for name in sensitivities]
        rebuilds = [p for p in paths if self._parameters[p].needs_rebuild]
        if rebuilds:
            raise ValueError(f"sensitivities: {', '.join(rebuilds)} shape the mesh or the tool; a derivative with "
                             "respect to them is not defined on one mesh")
        if paths and self._direct_possible(paths):
            return self._evaluate_direct(paths, progress)
        if paths and base is not None and base.parameters == self.values and not base.sensitivities:
            history = History(base.columns, base.rows, dict(base.parameters), base.response)
        else:
            history = History(self.prepared.columns, self._run(progress, reuse=True), self.values, self.response)
        if paths:
            self._finite_differences(history, paths, relative_step, differences == "forward", tasks_comm)
        return history

    # -- sensitivities ------------------------------------------------------------------------------------------
    def direct_sensitivities(self, names: Iterable[str]) -> bool:
        """Whether :meth:`evaluate` gives these parameters' sensitivities directly (in the run itself, about half
        a run's cost more) rather than by finite differences (a run or two more per parameter)."""
        return self._direct_possible([self.resolve(name) for name in names])

    def _direct_possible(self, paths) -> bool:
        """Punches on one law without internal variables, for parameters of that law. An inclusion's law holds
        the same parameters scaled, in Constants of its own, which the direct method would not see."""
        driver = self.prepared.driver
        if driver.kind not in ("smooth_punch", "flat_punch") or self.prepared.problem.state is not None:
            return False
        if isinstance(self.prepared.law, CellwiseLaw):
            return False
        return all(self._variable_of(path) is not None for path in paths)

    def _variable_of(self, path: str):
        """The ufl.variable of a parameter of the law (None for any other parameter)."""
        (elastic, _), _ = self._law_parts()
        law = self.prepared.law
        section, _, name = path.rpartition(".")
        if section == "material.soft_inclusion" and isinstance(law, SoftInclusion):
            return law.variables().get(name)
        return elastic.variables().get(name) if section == "material" else None

    def _direct_forms(self, paths):
        """Compiled once per parameter set: dR/dp, dRf/dp and dRf/du[w] for the punch's reaction Rf."""
        key = tuple(paths)
        if key not in self._sensitivity_forms:
            driver = self.prepared.driver
            problem = self.prepared.problem
            group = driver.GROUP if driver.kind == "flat_punch" else driver.layout.surface
            reaction = problem.reaction_functional(group, 1)
            residual = problem.residual()
            entries = []
            for path in paths:
                variable = self._variable_of(path)
                w = dolfinx.fem.Function(problem.space, name="state_sensitivity")  # the name goes into C code
                entries.append({
                    "w": w,
                    "dR": compile_form(_diff_form(residual, variable), quadrature_degree=problem.quadrature_degree,
                                       label="sensitivity_residual"),
                    "dRf_dp": compile_form(_diff_form(reaction, variable), label="sensitivity_reaction"),
                    "dRf_du": compile_form(ufl.derivative(reaction, problem.unknown, w), label="sensitivity_reaction"),
                })
            self._sensitivity_forms[key] = entries
        return self._sensitivity_forms[key]

    def _evaluate_direct(self, paths, progress=None) -> History:
        entries = self._direct_forms(paths)
        driver = self.prepared.driver
        solver = driver.stepper.solver
        comm = self.comm
        scale = -driver.layout.symmetry_factor  # force = -symmetry x reaction
        derivatives = {path: [] for path in paths}

        def on_step(row):
            solver.solve_tangent([e["dR"] for e in entries], [e["w"] for e in entries])
            for path, e in zip(paths, entries):
                local = dolfinx.fem.assemble_scalar(e["dRf_dp"]) + dolfinx.fem.assemble_scalar(e["dRf_du"])
                derivatives[path].append(scale * comm.allreduce(local, op=MPI.SUM))

        rows = self._run(on_step, progress)
        return History(self.prepared.columns, rows, self.values, self.response,
                       {path: np.array(d) for path, d in derivatives.items()}, "direct")

    def _finite_differences(self, history: History, paths, relative_step: float, forward: bool = False,
                            tasks_comm=None) -> None:
        base_values = self.values
        response = self.response
        released = history.column("released_nodes")
        plans = []
        for path in paths:
            value = base_values[path]
            parameter = self._parameters[path]
            step = relative_step * (max(abs(value), parameter.difference_scale) or 1.0)
            # both sides where the range allows; at a bound (friction 0, say) the one side inside it
            sides = [sign for sign in (1.0, -1.0) if parameter.low <= value + sign * step <= parameter.high]
            if forward:
                sides = sides[:1]
            if not sides:
                raise ValueError(f"sensitivity of {path}: its range [{parameter.low}, {parameter.high}] is narrower "
                                 f"than the difference step {step:g}")
            plans.append((path, value, step, sides))
        runs = self._perturbed_runs(plans, tasks_comm)
        methods = set()
        times = history.time_s
        for path, value, step, sides in plans:
            columns = {0.0: (history.column(response), released)}
            unlike = []  # where a perturbed run's rows stop matching the base run's
            for sign in sides:
                moved_times, moved_response, moved_released = runs[path, sign]
                if np.array_equal(moved_times, times):
                    columns[sign] = (moved_response, moved_released)
                    continue
                # a release decision moved a substep near the rupture (the substeps follow the release
                # ratio): compared at the base run's times, undefined from the first row that differs
                n = min(moved_times.size, times.size)
                differ = np.flatnonzero(moved_times[:n] != times[:n])
                unlike.append(int(differ[0]) if differ.size else n)
                at = np.clip(np.searchsorted(moved_times, times, side="right") - 1, 0, moved_times.size - 1)
                columns[sign] = (np.interp(times, moved_times, moved_response), moved_released[at])
            high, low = max(columns), min(columns)
            methods.add("central differences" if len(sides) == 2 else
                        "forward differences" if forward else "one-sided differences")
            derivative = (columns[high][0] - columns[low][0]) / ((high - low) * step)
            changed = np.flatnonzero(np.any([columns[sign][1] != released for sign in sides], axis=0))
            if unlike:
                changed = np.union1d(changed, [min(unlike)])
            if changed.size:
                derivative[changed[0]:] = np.nan
                history.sensitivity_undefined_from_s[path] = float(history.rows[changed[0]]["time_s"])
            history.sensitivities[path] = derivative
        history.sensitivity_method = " and ".join(sorted(methods))

    def _perturbed_runs(self, plans, tasks_comm) -> dict:
        """(path, side) -> (time, response, released nodes) per row of the run with that parameter moved by
        side x step. With ``tasks_comm`` the runs are shared out over its ranks (rank r runs r, r + size, ...),
        each rank holding the whole model, and gathered on all of them: the same numbers as on one rank."""
        tasks = [(path, value + sign * step, sign) for path, value, step, sides in plans for sign in sides]
        rank, size = (tasks_comm.rank, tasks_comm.size) if tasks_comm is not None else (0, 1)
        if size > 1 and self.comm.size != 1:
            raise ValueError("evaluate: finite-difference runs shared over ranks need a model of its own on each "
                             "rank (prepare it with comm=MPI.COMM_SELF)")
        base = {path: value for path, value, _, _ in plans}
        done, failure = {}, None
        try:
            for index, (path, moved, sign) in enumerate(tasks):
                if index % size != rank:
                    continue
                self.set_parameters({path: moved})
                try:
                    rows = self._run(reuse=True)
                finally:
                    self.set_parameters({path: base[path]})
                done[path, sign] = (np.array([r["time_s"] for r in rows]),
                                    np.array([r[self.response] for r in rows]),
                                    np.array([r["released_nodes"] for r in rows]))
        except Exception as error:
            if size == 1:
                raise
            failure = f"rank {rank}: {type(error).__name__}: {error}"
        if size > 1:
            failures = [f for f in tasks_comm.allgather(failure) if f is not None]
            if failures:
                raise RuntimeError(f"a finite-difference run failed ({failures[0]})")
            done = {key: run for part in tasks_comm.allgather(done) for key, run in part.items()}
        return done


def _diff_form(form: ufl.Form, variable) -> ufl.Form:
    """d(form)/d(variable) integral by integral (``ufl.derivative`` does not take a Constant; ``ufl.diff`` with
    respect to the Constant's ``ufl.variable`` does)."""
    return ufl.Form([integral.reconstruct(integrand=ufl.diff(integral.integrand(), variable))
                     for integral in form.integrals()])


def prepare(scenario: Scenario | str, *, comm=MPI.COMM_WORLD) -> Model:
    """A :class:`Model` of ``scenario`` (a Scenario or the path of a TOML file), built once."""
    if not isinstance(scenario, Scenario):
        scenario = Scenario.from_toml(scenario)
    return Model(scenario, comm=comm)


__all__ = ["History", "Model", "ModelParameter", "ScenarioError", "prepare", "unit_of"]
