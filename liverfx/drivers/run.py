"""The scenario runner behind ``liverfx run SCENARIO.toml``: one :class:`~liverfx.scenario.Scenario` in, files out.

:func:`prepare_run` maps a scenario onto the pieces of liverfx (mesh, law, tool, boundary conditions, driver)
without solving anything; :func:`run_scenario` runs it and writes, in the output folder,

- ``history.csv``: ``time_s, displacement_mm, force_N``, then ``point<i>_ux_mm, point<i>_uy_mm`` for each tracked
  point ``track_points_mm[i]`` (its displacement in mm), then ``crack_length_mm, released_nodes,
  newton_iterations`` (every iteration since the row before: those of failed solves, cut-backs and trial
  releases undone included);
- ``summary.json``: the resolved scenario, ``status`` ("completed" or "failed" with ``error``), peak force, final
  displacement, steps, Newton iterations, wall time, dofs, ranks, the dolfinx version and the driver's figures;
- ``force_depth.png``: the force against the displacement;
- ``deformed.png``: the deformed mesh coloured by the von Mises stress, the crack and the tool drawn
  (:func:`render_stress_picture`; when pyvista and an off-screen OpenGL exist, else ``summary.json`` says why not);
- ``scenario.toml``: the scenario as run, every default filled in (``liverfx run`` reads it back to the same run).

``summary.json``'s ``provenance`` holds the versions (liverfx, dolfinx, PETSc, gmsh, numpy, Python), the git
commit of the checkout liverfx ran from and the command line (:mod:`liverfx.provenance`).

Signs: the displacement is positive into the tissue (along -y) and the force positive when the tool pushes into
the tissue. Forces, areas and energies are for the whole body (a half slab's are doubled).

How each part of a scenario is modelled:

- geometry ``plane_slab``: the rear y = 0 is fixed, the tool acts on the front y = H at x = 0. With ``half`` the
  line x = 0 is a symmetry line (held in x), and it is the crack path of a needle.
  ``axisymmetric_block``: the base is fixed, the tool acts on the top at the axis. With ``channel_radius_mm`` =
  r0 = 0 the axis is held in r; with r0 > 0 the wall of the pre-cut channel (x = r0) is the crack path of a
  needle, and without a crack it is held in r too (a closed channel: the regularised axis).
  ``side_condition = "roller"`` holds the slab's side (the block's outer face) in x.
- ``needle`` and ``round_probe``: a rigid tool in penalty contact driven by
  :class:`~liverfx.drivers.insertion.ContactInsertion`, with a crack for a needle when [fracture] is enabled.
  A needle in a channel of radius r0 is a :class:`~liverfx.geometry.tools.ChannelNeedle`: the needle's cone moved
  out by r0, its axis at x = r0, so that its tip sits on the channel wall (the crack area is still pi d per mm).
  These runs use a backtracking line search unless [solver.snes] says otherwise
  (:data:`liverfx.drivers.insertion.INSERTION_SNES_DEFAULTS`).
- ``flat_punch`` (axisymmetric block only: the block gets a vertex at the punch edge): the top nodes with
  r <= radius are bonded to it, u = (0, -d(t)); the force is minus the reaction of that constraint in y.
  ``smooth_punch``: every top (front) node has u_y = -d(t) exp(-(r/w)^2) at its reference radius r (|x| on the
  slab) and is free in r; the force is minus the net axial reaction on the whole top face.
- ``[loading] control = "force"`` (round probe only). Kobayashi (2009) loads one node of the front with the
  force. liverfx spreads it as a uniform dead pressure over the probe's footprint, |x| <= radius on the front
  (r <= radius on the top of a block), with pressure = F(t) / (footprint area); the footprint is integrated with a
  quadrature of degree :data:`FOOTPRINT_QUADRATURE_DEGREE` and the same rule carries the load, so the applied
  resultant is F(t) exactly even where the footprint's edge falls inside a facet. There is no contact and no tool
  surface; the reported displacement is the tool point's: the mean of -u_y over the footprint (same weights).
- an inclusion (the vena cava) carries ``material.build_inclusion()`` on its cells through
  :class:`~liverfx.materials.cellwise.CellwiseLaw`.
- tracked points: the displacement at each point, evaluated by the rank that owns a cell containing it and
  shared with every rank.
"""

from __future__ import annotations

import contextlib
import math
import signal
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import dolfinx.fem
import numpy as np
import ufl
from mpi4py import MPI

from liverfx import _compat
from liverfx.boundary import constant
from liverfx.contact import ContactFormChanged, KarnoppShaftFriction, ToolFormChanged
from liverfx.cohesive import CohesiveSpec
from liverfx.drivers.insertion import (FIRST_INTERVAL_SUBSTEPS, MAX_RELEASE_HALVINGS, ContactInsertion,
                                       ContactSettings, CrackSpec, Discretisation, InsertionLayout, SolverSettings,
                                       ToolPath)
from liverfx.forms import compile_form
from liverfx.geometry import groups
from liverfx.geometry.tools import ChannelNeedle, Needle, make_tool
from liverfx.io import atomic_write_text, write_csv, write_json, write_xdmf_atomically
from liverfx.materials.cellwise import CellwiseLaw
from liverfx.materials.inclusion import SoftInclusion
from liverfx.problem import SolidProblem
from liverfx.provenance import provenance
from liverfx.release import ReleaseSettings
from liverfx.scenario import CONTACT_TOOLS, Scenario, ScenarioError
from liverfx.solve.snes import SolverDivergedError
from liverfx.solve.stepper import StepFailedError, Stepper

HISTORY_FILE, SUMMARY_FILE, PLOT_FILE = "history.csv", "summary.json", "force_depth.png"
#: The displacement at the last step for ParaView (XDMF, its data in fields.h5 beside it).
FIELDS_FILE = "fields.xdmf"
STRESS_PICTURE_FILE = "deformed.png"
SCENARIO_FILE = "scenario.toml"
LEADING_COLUMNS = ["time_s", "displacement_mm", "force_N"]
TRAILING_COLUMNS = ["crack_length_mm", "released_nodes", "newton_iterations"]

#: Quadrature degree of the force-controlled footprint: the footprint's edge usually falls inside a facet, and the
#: indicator |x| <= radius is sampled at this rule's points (11 Gauss points per facet).
FOOTPRINT_QUADRATURE_DEGREE = 21

#: Cell group of the inclusion in plane_slab meshes.
INCLUSION_GROUP = groups.VENA_CAVA


def point_columns(index: int) -> list[str]:
    return [f"point{index}_ux_mm", f"point{index}_uy_mm"]


#: With [tool.shaft_friction]: Okamura's shaft friction (included in force_N).
SHAFT_FRICTION_COLUMNS = ["shaft_friction_N"]
#: A tool in contact that cuts a crack: the length of opened crack face the shaft touches (what a shaft friction
#: acts on; :meth:`liverfx.contact.RigidToolContact.contact_length_mm`).
SHAFT_CONTACT_COLUMNS = ["contact_length_mm"]


def cuts_a_shaft_channel(scenario: Scenario) -> bool:
    """A tool in contact whose crack faces it slides along: where the shaft's contact length is measured."""
    return scenario.has_crack and scenario.tool.kind in CONTACT_TOOLS


def history_columns(scenario: Scenario) -> list[str]:
    """The columns of history.csv, in order."""
    tracked = [c for i in range(len(scenario.output.track_points_mm)) for c in point_columns(i)]
    shaft = SHAFT_FRICTION_COLUMNS if scenario.tool.shaft_friction is not None else []
    contact = SHAFT_CONTACT_COLUMNS if cuts_a_shaft_channel(scenario) else []
    return LEADING_COLUMNS + tracked + TRAILING_COLUMNS + shaft + contact


@dataclass
class RunResult:
    rows: list[dict]
    summary: dict
    columns: list[str] = field(default_factory=list)
    out_dir: Path | None = None


class RunFailedError(RuntimeError):
    """A step failed, or the run was stopped (``status`` = "interrupted"), or liverfx itself raised (``unexpected``:
    a fault to report, with its traceback); ``result`` holds what was computed, already written."""

    def __init__(self, result: RunResult, cause: BaseException):
        self.result, self.cause = result, cause
        self.unexpected = not isinstance(cause, EXPECTED_FAILURES)
        super().__init__(f"{result.summary.get('source', 'scenario')}: the run failed after "
                         f"{len(result.rows)} step(s): {cause}")


class RunInterrupted(RuntimeError):
    """SIGTERM (or SIGUSR1) arrived: the state after the last step was saved (``liverfx run S.toml --resume DIR`` continues)."""


#: How a run may end early without a fault of liverfx's own.
EXPECTED_FAILURES = (StepFailedError, SolverDivergedError, RunInterrupted)


#: liverfx run's checkpoints: in the results folder, every this many output steps, and when SIGTERM arrives
CHECKPOINT_DIR, CHECKPOINT_EVERY_STEPS = "checkpoint", 10
#: The signals that save the state and stop a run: SIGTERM (a scheduler's stop; srun passes it to every rank) and
#: SIGUSR1, which Open MPI's mpirun forwards to the ranks (on SIGTERM it kills them at once).
STOP_SIGNALS = (signal.SIGTERM, signal.SIGUSR1)


class Checkpointing:
    """When a stepped run saves its state (:mod:`liverfx.checkpoint`): after every ``every_steps``-th output step
    (0: none) and after the step during which SIGTERM arrived on any rank, which then ends the run with
    :class:`RunInterrupted`. :meth:`catching_sigterm` installs the handler."""

    def __init__(self, directory, every_steps: int = CHECKPOINT_EVERY_STEPS):
        if not (isinstance(every_steps, int) and every_steps >= 0):
            raise ValueError(f"checkpoints: every_steps must be an integer >= 0, got {every_steps!r}")
        self.directory, self.every_steps = Path(directory), every_steps
        self.terminate = False
        self.saved_after_steps: int | None = None

    @contextlib.contextmanager
    def catching_sigterm(self):
        """Within: SIGTERM and SIGUSR1 only set a flag, acted on after the current step (when the state is
        consistent). Outside the main thread, which alone may take signals, the host keeps them."""
        def note(signum, frame):
            self.terminate = True

        if threading.current_thread() is not threading.main_thread():
            yield self
            return
        previous = {number: signal.signal(number, note) for number in STOP_SIGNALS}
        try:
            yield self
        finally:
            for number, handler_before in previous.items():
                signal.signal(number, handler_before)

    def after_step(self, prepared: "PreparedRun") -> None:
        steps = prepared.output_steps_done()
        if steps is None:  # an insertion's substep: a signal waits for the output step that ends it
            return
        stop = prepared.comm.allreduce(self.terminate, op=MPI.LOR)
        if stop or (self.every_steps and steps % self.every_steps == 0):
            prepared.save_checkpoint(self.directory)
            self.saved_after_steps = steps
        if stop:
            raise RunInterrupted(f"stopped by a signal after {steps} step(s); the state is saved in "
                                 f"{self.directory}")


class RebuildNeeded(ScenarioError):
    """The prepared forms cannot take a new value (it changes their form, not a Constant): build again."""


def _error(scenario: Scenario, where: str, message: str, value=None) -> ScenarioError:
    shown = "" if value is None else f", got {value!r}"
    return ScenarioError(f"{scenario.source}: {where} {message}{shown}")


# --- geometry, law, tool -----------------------------------------------------------------------------------------

def _mesh_builders(scenario: Scenario):
    """(the gmsh model function, the distributed-mesh function, their keyword arguments) of the scenario's
    geometry: the one mapping from a [geometry] section to a builder call."""
    from liverfx.geometry.axisymmetric import axisymmetric_block, axisymmetric_block_model
    from liverfx.geometry.slab import Inclusion, plane_slab, plane_slab_model

    g = scenario.geometry
    refine = dict(refine_size_mm=g.refine_size_mm, refine_depth_mm=g.refine_depth_mm,
                  refine_band_mm=g.refine_band_mm)
    inclusion = Inclusion(tuple(g.inclusion_center_mm), tuple(g.inclusion_semi_axes_mm)) if g.has_inclusion else None
    if g.kind == "axisymmetric_block":
        tool_radius = scenario.tool.radius_mm if scenario.tool.kind == "flat_punch" else None
        return axisymmetric_block_model, axisymmetric_block, dict(
            radius_mm=g.radius_mm, height_mm=g.height_mm, mesh_size_mm=g.mesh_size_mm,
            channel_radius_mm=g.channel_radius_mm, tool_radius_mm=tool_radius, inclusion=inclusion, **refine)
    grid = g.coarse or g.structured
    return plane_slab_model, plane_slab, dict(width_mm=g.width_mm, height_mm=g.height_mm,
                                              mesh_size_mm=g.mesh_size_mm, coarse=g.coarse, half=g.half,
                                              inclusion=inclusion, structured=g.structured,
                                              **({} if grid else refine))


def build_mesh(scenario: Scenario, comm=MPI.COMM_WORLD, cell_owners=None):
    """The scenario's TaggedMesh (a builder's refusal becomes a ScenarioError naming [geometry]), its cells on
    ``cell_owners`` when given (a checkpoint's)."""
    _, distributed, arguments = _mesh_builders(scenario)
    try:
        return distributed(**arguments, comm=comm, cell_owners=cell_owners)
    except ValueError as error:
        raise _error(scenario, "[geometry]", f"cannot be meshed: {error}") from None


def write_mesh_file(scenario: Scenario, path) -> dict:
    """The scenario's mesh as a gmsh .msh file at ``path`` (built in this process); returns the builder's
    figures."""
    from liverfx.geometry.gmsh_model import write_msh

    model, _, arguments = _mesh_builders(scenario)
    try:
        name, build = model(**arguments)
    except ValueError as error:
        raise _error(scenario, "[geometry]", f"cannot be meshed: {error}") from None
    return write_msh(name, build, path)


def smallest_step_s(scenario: Scenario) -> float:
    """The shortest time step a run of ``scenario`` can take: a load step (for a needle or probe, the first
    interval's split before contact, ``FIRST_INTERVAL_SUBSTEPS``) halved ``max_cutbacks`` times and, with a
    crack, a step split before the first rupture, shortened to a release path and its substep, and that halved
    as often as a release path may halve it (:class:`ReleaseSettings`, ``MAX_RELEASE_HALVINGS``)."""
    step_s = scenario.loading.end_time_s / scenario.loading.num_steps
    first_s = step_s / FIRST_INTERVAL_SUBSTEPS if scenario.tool.kind in CONTACT_TOOLS else step_s
    shortest_s = first_s / 2 ** scenario.solver.max_cutbacks
    if scenario.has_crack:
        release = ReleaseSettings(release_substeps=scenario.fracture.release_substeps)
        path_s = step_s / release.max_ratio_substeps * release.release_fraction
        shortest_s = min(shortest_s, path_s / release.release_substeps / 2 ** MAX_RELEASE_HALVINGS)
    return shortest_s


def build_law(scenario: Scenario, tagged):
    """The tissue's law; with a meshed inclusion a CellwiseLaw that gives the inclusion's cells their own, with a
    soft inclusion the law scaled in its region (:mod:`liverfx.materials.inclusion`)."""
    m = scenario.material
    options = {}
    if m.model == "kobayashi_fractional":
        # the fast history's kernel is fitted on [min_step_s / 2, max_time_s]: cover every step the run can take
        if "history_max_time_s" not in m.options:
            options["history_max_time_s"] = max(100.0, 1.01 * scenario.loading.end_time_s)
        if "history_min_step_s" not in m.options:
            options["history_min_step_s"] = smallest_step_s(scenario)
    law = m.build(**options)
    if m.soft_inclusion is not None:
        return SoftInclusion(law, **m.soft_inclusion.law_values(scenario.geometry))
    if not scenario.geometry.has_inclusion:
        return law
    return CellwiseLaw(tagged, INCLUSION_GROUP, m.build_inclusion(**options), law)


# --- tracked points ------------------------------------------------------------------------------------------------

class PointProbe:
    """Displacements (mm) at fixed reference points, the same on every rank: each point is evaluated by one rank
    (the lowest that owns a cell containing it) and summed over ranks."""

    def __init__(self, problem, points_mm, what: str = "point"):
        self.problem = problem
        mesh = problem.mesh
        self.comm = mesh.comm
        self.points = np.zeros((len(points_mm), 3))
        if len(points_mm):
            self.points[:, :2] = np.asarray(points_mm, dtype=float)
        cells = np.asarray(_compat.colliding_cells(mesh, self.points), dtype=np.int32) if len(points_mm) else \
            np.zeros(0, dtype=np.int32)
        rank_having = np.where(cells >= 0, self.comm.rank, self.comm.size).astype(np.int64)
        owner = np.empty_like(rank_having)
        self.comm.Allreduce(rank_having, owner, op=MPI.MIN)
        missing = np.flatnonzero(owner == self.comm.size)
        if missing.size:
            i = int(missing[0])
            raise ValueError(f"{what}[{i}] = {list(self.points[i, :2])} mm lies in no cell of the mesh")
        self._mine = owner == self.comm.rank
        self._cells = cells

    def displacements_mm(self) -> np.ndarray:
        """(points, 2) array of u."""
        local = np.zeros((self.points.shape[0], 2))
        if self._mine.any():
            values = self.problem.displacement_function().eval(self.points[self._mine], self._cells[self._mine])
            local[self._mine] = np.asarray(values).reshape(-1, 2)
        total = np.zeros_like(local)
        self.comm.Allreduce(local, total, op=MPI.SUM)
        return total


# --- drivers --------------------------------------------------------------------------------------------------------

def _sum_over_ranks(comm, compiled) -> float:
    return comm.allreduce(dolfinx.fem.assemble_scalar(compiled), op=MPI.SUM)


class _Layout:
    """Where things are: the loaded surface, the fixed groups, the symmetry line, the weights of a half model."""

    def __init__(self, scenario: Scenario):
        g = scenario.geometry
        self.block = g.kind == "axisymmetric_block"
        self.surface = groups.TOP if self.block else groups.FRONT
        self.surface_y_mm = g.height_mm
        self.thickness_mm = 1.0 if self.block else g.thickness_mm
        self.symmetry_factor = 2.0 if (not self.block and g.half) else 1.0
        # the line at the tool axis: the block's axis (or channel wall), the half slab's symmetry line
        self.axis_line = groups.AXIS if self.block else (groups.SYMMETRY if g.half else None)
        self.fixed = [(groups.BASE, 0), (groups.BASE, 1)] if self.block else [(groups.REAR, 0), (groups.REAR, 1)]
        if g.side_condition == "roller":
            self.fixed.append((groups.OUTER if self.block else groups.SIDE, 0))
        self.channel_radius_mm = g.channel_radius_mm if self.block else 0.0


class _ContactDriver:
    """round_probe / needle: ContactInsertion along the load history (depth = the prescribed displacement)."""

    kind = "contact"

    def __init__(self, scenario: Scenario, tagged, law, layout: _Layout):
        s, tool_spec = scenario, scenario.tool
        self.scenario, self.layout = s, layout
        tool = self._tool(s, layout)
        axis_x = layout.channel_radius_mm if isinstance(tool, ChannelNeedle) else 0.0
        crack = self._crack_spec(s, layout)  # a node-release path (CrackSpec) or a cohesive one, or None
        node_release = isinstance(crack, CrackSpec)
        crack_numerics = {} if not node_release else dict(release_substeps=s.fracture.release_substeps,
                                                           ratio_step=s.fracture.release_ratio_step)
        fixed = list(layout.fixed)
        if crack is None and layout.axis_line is not None:
            fixed.append((layout.axis_line, 0))
        contact_groups = [layout.surface] + ([layout.axis_line] if crack is not None else [])
        c = s.solver.contact
        self.insertion = ContactInsertion(
            tagged, law, tool,
            InsertionLayout(s.geometry.mode, layout.surface_y_mm, contact_groups, fixed,
                            thickness_mm=layout.thickness_mm, symmetry_factor=layout.symmetry_factor,
                            tool_axis_x_mm=axis_x),
            crack=crack if node_release else None, cohesive=None if node_release else crack,
            discretisation=Discretisation(s.solver.degree, s.solver.formulation,
                                                       s.solver.quadrature_degree),
            contact=ContactSettings(
                penalty_factor=c.penalty_scale, penalty_smoothing_mm=c.penalty_smoothing_mm,
                augmentations=c.augmentations, penetration_tolerance_mm=c.penetration_tolerance_mm,
                friction_coefficient=tool_spec.friction_coefficient, slip_regularisation_mm=c.friction_slip_mm,
                push_held_tissue=c.push_held_tissue, penalty_length_mm=c.penalty_length_mm,
                # Shaft friction acts on the crack faces the needle slides along (released part only); on the
                # free surface it would stick the tissue to the tip and keep the crack from opening.
                friction_groups=[layout.axis_line] if crack is not None else None),
            solver=SolverSettings(s.solver.snes, max_cutbacks=s.solver.max_cutbacks,
                                  fallback_line_search=s.solver.fallback_line_search_type),
            release=ReleaseSettings(**crack_numerics))
        self.problem = self.insertion.problem
        self.tool, self.tool_axis_x_mm, self.crack = tool, axis_x, crack
        self.shaft_friction = self._karnopp(s)

    @staticmethod
    def _tool(scenario: Scenario, layout: _Layout):
        spec, r0 = scenario.tool, layout.channel_radius_mm
        if spec.kind == "needle":
            needle = Needle(spec.diameter_mm, spec.tip_angle_deg, tip_radius_mm=spec.tip_radius_mm)
            if r0 > 0.0 and needle.rounded_tip and scenario.fracture.model == "cohesive":
                raise _error(scenario, "[tool] tip_radius_mm", f"must be 0 with the cohesive crack in a channel "
                             f"(radius {r0:g} mm): the channel model rounds the cone's apex on the channel wall, "
                             f"where it presses the face along the path instead of wedging it open (the real "
                             f"needle's rounded apex lies inside the channel, where there is no tissue)",
                             needle.tip_radius_mm)
            if r0 > 0.0 and needle.tip_radius_mm >= needle.shaft_radius_mm - r0:
                raise _error(scenario, "[tool] tip_radius_mm", f"must be below the needle radius minus the channel "
                             f"radius ({needle.shaft_radius_mm - r0:g} mm): the tip sits on the channel wall",
                             needle.tip_radius_mm)
            return ChannelNeedle(needle, r0) if r0 > 0.0 else needle
        return make_tool("round_probe", diameter_mm=spec.diameter_mm)

    @staticmethod
    def _crack_spec(scenario: Scenario, layout: _Layout) -> CrackSpec | CohesiveSpec | None:
        """The crack along the axis line, or None. Gokgol's crack area per mm: the needle's circumference, or the
        plane slit's depth (the thickness)."""
        if not scenario.has_crack:
            return None
        area_per_length = math.pi * scenario.tool.diameter_mm if layout.block else layout.thickness_mm
        f = scenario.fracture
        if f.model == "cohesive":
            # the needle opens the face by at most its radius less the channel's: a face it cannot open fully
            # would never be cut
            reach = 0.5 * scenario.tool.diameter_mm - layout.channel_radius_mm
            if not f.critical_opening_mm < reach:
                raise _error(scenario, "[fracture] critical_opening_mm", f"must be below the needle radius minus the "
                             f"channel radius ({reach:g} mm): the needle could not open the face fully",
                             f.critical_opening_mm)
            return CohesiveSpec(layout.axis_line, f.toughness_J_m2, area_per_length,
                                critical_opening_mm=f.critical_opening_mm,
                                elastic_opening_fraction=f.elastic_opening_fraction,
                                contact_stiffness_ratio=f.contact_stiffness_ratio,
                                contact_smoothing_ratio=f.contact_smoothing_ratio, precut_mm=f.precut_mm)
        return CrackSpec(layout.axis_line, scenario.fracture.toughness_J_m2, area_per_length,
                         increment_mm=scenario.fracture.increment_mm, precut_mm=scenario.fracture.precut_mm,
                         tip_cuts=scenario.fracture.tip_cuts)

    def update(self, scenario: Scenario, layout: _Layout) -> None:
        """Take the scenario's new tool size and angle, thickness, friction, contact scales and toughness into
        the prepared forms and the crack loop (nothing is compiled)."""
        insertion, c = self.insertion, scenario.solver.contact
        try:
            tool = self._tool(scenario, layout)
        except ValueError as error:
            raise _error(scenario, "[tool]", f"does not fit the prepared model: {error}") from None
        try:
            insertion.contact.update_tool(tool)
        except ToolFormChanged as error:
            raise RebuildNeeded(f"{scenario.source}: [tool] {error}") from None
        if (c.augmentations > 0) != insertion.contact.augmented:
            raise RebuildNeeded(f"{scenario.source}: [solver.contact] augmentations {c.augmentations}: the contact "
                                "forms were built " + ("with" if insertion.contact.augmented else "without") +
                                " a multiplier")
        if c.push_held_tissue != (insertion.contact.held_line is not None):
            raise RebuildNeeded(f"{scenario.source}: [solver.contact] push_held_tissue {c.push_held_tissue}: the "
                                "contact forms were built " + ("with" if insertion.contact.held_line is not None
                                                               else "without") + " a held line")
        insertion.contact.penetration_tolerance_mm = c.penetration_tolerance_mm
        insertion.stepper.max_augmentations = c.augmentations
        insertion.stepper.fallback_line_search = scenario.solver.fallback_line_search_type
        insertion.stepper.max_cutbacks = scenario.solver.max_cutbacks
        self.tool = tool
        self.scenario, self.layout = scenario, layout
        self.shaft_friction = self._karnopp(scenario)
        insertion.problem.kinematics.thickness_mm = layout.thickness_mm
        insertion.contact.friction_coefficient.value = scenario.tool.friction_coefficient
        insertion.contact.slip_regularisation_mm.value = c.friction_slip_mm
        if insertion.penalty_factor is not None:
            insertion.penalty_factor = c.penalty_scale
        insertion.fixed_penalty_length_mm = c.penalty_length_mm
        if insertion.cohesive is not None:
            self.crack = self._crack_spec(scenario, layout)
            if not isinstance(self.crack, CohesiveSpec):
                raise RebuildNeeded(f"{scenario.source}: [fracture] model {scenario.fracture.model}: the forms were "
                                    "built for a cohesive path")
            insertion.cohesive.set_parameters(self.crack.toughness_J_m2, self.crack.critical_opening_mm,
                                              self.crack.elastic_opening_fraction)
            insertion.cohesive.precut_mm = self.crack.precut_mm  # from the next reset on
            insertion.cohesive_stiffness_ratio = self.crack.contact_stiffness_ratio
            insertion.cohesive_smoothing_ratio = self.crack.contact_smoothing_ratio
        elif scenario.has_cohesive_crack:
            raise RebuildNeeded(f"{scenario.source}: [fracture] model cohesive: the forms were built without one")
        try:
            insertion.update_penalty()
        except ContactFormChanged as error:  # the cohesive law's smoothing switched on or off
            raise RebuildNeeded(f"{scenario.source}: [fracture] contact_smoothing_ratio "
                                f"{scenario.fracture.contact_smoothing_ratio:g}: {error}") from None
        if insertion.crack is not None:
            self.crack = self._crack_spec(scenario, layout)
            if not isinstance(self.crack, CrackSpec):
                raise RebuildNeeded(f"{scenario.source}: [fracture] model {scenario.fracture.model}: the forms were "
                                    "built for a node-release path")
            insertion.crack.toughness_J_m2 = float(self.crack.toughness_J_m2)
            insertion.crack.area_per_length_mm = self.crack.area_per_length_mm
            insertion.crack.precut_mm = self.crack.precut_mm  # the path's cut from the next reset on
            insertion.tip_cuts = self.crack.tip_cuts

    @property
    def stepper(self) -> Stepper:
        return self.insertion.stepper

    def output_steps_done(self, rows) -> int | None:
        insertion = self.insertion
        return insertion.output_steps_done if insertion.last_row_ends_output_step else None

    @property
    def checkpoint_functions(self) -> dict:
        return self.insertion.checkpoint_functions

    def checkpoint_state(self) -> dict:
        return self.insertion.checkpoint_state()

    def restore_checkpoint_state(self, state: dict) -> None:
        self.insertion.restore_checkpoint_state(state)

    def run(self, times_s, on_row: Callable[[dict], None]) -> None:
        ld = self.scenario.loading
        path = ToolPath(tuple(ld.time_s), tuple(float(ld.tool_depth_mm_at(t)) for t in ld.time_s))

        def convert(row):
            row = {**row, "displacement_mm": row["depth_mm"]}
            if self.crack is not None:
                row["contact_length_mm"] = self.insertion.contact.contact_length_mm()
            if self.shaft_friction is not None:
                row.update(self._shaft_friction(row))
            on_row(row)

        self.insertion.run(path, times_s, progress=convert)

    @staticmethod
    def _karnopp(scenario: Scenario) -> KarnoppShaftFriction | None:
        spec = scenario.tool.shaft_friction
        return None if spec is None else KarnoppShaftFriction(**spec)

    # Model reuses a solve when only the shaft friction changed (the parameters that act after the solve)
    def before_after_solve(self, rows: list[dict]) -> list[dict]:
        """``rows`` without the shaft friction: the solve's own rows, to which :meth:`after_solve` adds it."""
        return [{**row, "force_N": row["force_N"] - row["shaft_friction_N"], "shaft_friction_N": 0.0}
                for row in rows]

    def after_solve(self, rows: list[dict]) -> list[dict]:
        """The solve's ``rows`` (:meth:`before_after_solve`) with the shaft friction at its current values."""
        return [{**row, **self._shaft_friction(row)} for row in rows]

    def _shaft_friction(self, row: dict) -> dict:
        """Okamura's shaft friction at this row: the needle's speed (the tissue along the shaft taken at rest)
        times the contact length, added to the force. Under displacement control the stick band's applied force
        is unknown and taken as 0, so a needle at rest carries no shaft friction."""
        speed = self.scenario.loading.rate_at(row["time_s"])
        friction = float(self.shaft_friction.force_N(speed, row["contact_length_mm"]))
        return {"shaft_friction_N": friction, "force_N": row["force_N"] + friction}

    def summary(self, rows: list[dict]) -> dict:
        c = self.scenario.solver.contact
        work = [r["tool_work_Nmm"] for r in rows]
        significant = [r["energy_balance_rel_error"] for r in rows if work and r["tool_work_Nmm"] >= 0.01 * work[-1]]
        penetration = max((r["max_penetration_mm"] for r in rows), default=0.0)
        return {
            # the contact shape's diameter: for a needle in a channel, its cone moved out by r0 (d - 2 r0)
            "tool": {"kind": self.tool.kind, "model_diameter_mm": getattr(self.tool, "core", self.tool).diameter_mm,
                     "axis_x_mm": self.tool_axis_x_mm},
            "penalty_N_mm3": self.insertion.penalty_N_mm3,
            "max_penetration_mm": penetration,
            "penetration_tolerance_mm": c.penetration_tolerance_mm,
            "penetration_within_tolerance": penetration <= c.penetration_tolerance_mm,
            "energy_balance_max_rel_error": max(significant, default=0.0),
            "crack_path": None if self.crack is None else {
                "group": self.crack.group, "toughness_J_m2": self.crack.toughness_J_m2,
                "area_per_length_mm": self.crack.area_per_length_mm},
            "failed_releases": len(self.insertion.release_failures),
            **({"shaft_friction_max_N": max(r["shaft_friction_N"] for r in rows)}
               if self.shaft_friction is not None and rows else {}),
            "time_shares_s": dict(self.insertion.timings),
        }


class _SteppedDriver:
    """Common part of the drivers that own their problem and Stepper (punches, force control)."""

    def __init__(self, scenario: Scenario, tagged, law, layout: _Layout):
        s = scenario
        self.scenario, self.layout = s, layout
        self.problem = SolidProblem(tagged, s.geometry.mode, law, thickness_mm=layout.thickness_mm,
                                    degree=s.solver.degree, formulation=s.solver.formulation,
                                    quadrature_degree=s.solver.quadrature_degree)
        for group, component in layout.fixed:
            self.problem.fix(group, component)
        if layout.axis_line is not None:
            self.problem.fix(layout.axis_line, 0)
        self.comm = self.problem.mesh.comm

    def update(self, scenario: Scenario, layout: _Layout) -> None:
        """Take the scenario's new tool size and thickness (nothing is compiled)."""
        self.scenario, self.layout = scenario, layout
        self.problem.kinematics.thickness_mm = layout.thickness_mm

    def _make_stepper(self):
        s = self.scenario
        self.stepper = Stepper(self.problem, update_loads=self.update_loads, solver_options=dict(s.solver.snes),
                               max_cutbacks=s.solver.max_cutbacks,
                               fallback_line_search=s.solver.fallback_line_search_type)

    def run(self, times_s, on_row: Callable[[dict], None]) -> None:
        for t in times_s:
            record = self.stepper.step_to(float(t))
            displacement, force = self.measure(float(t))
            on_row({"time_s": float(t), "displacement_mm": displacement, "force_N": force,
                    "crack_length_mm": 0.0, "released_nodes": 0, "newton_iterations": record.newton_iterations})

    def summary(self, rows: list[dict]) -> dict:
        return {}

    #: a stepped driver's state is its problem's and its Stepper's
    checkpoint_functions: dict = {}

    def output_steps_done(self, rows) -> int:
        return len(rows)  # a row per output step

    def checkpoint_state(self) -> None:
        return None

    def restore_checkpoint_state(self, state) -> None:
        pass


class _FlatPunchDriver(_SteppedDriver):
    kind = "flat_punch"
    GROUP = groups.TOP_INNER

    def __init__(self, scenario, tagged, law, layout):
        super().__init__(scenario, tagged, law, layout)
        self.depth = constant(self.problem.mesh, 0.0)
        self.problem.fix(self.GROUP, 0, 0.0)
        self.problem.fix(self.GROUP, 1, self.depth)
        self._depth_mm = 0.0
        self._make_stepper()

    def update_loads(self, t_s: float) -> None:
        # the punch is bonded to the surface: in the air (before the onset) it leaves the tissue alone
        self._depth_mm = self.scenario.loading.tool_depth_mm_at(t_s)
        self.depth.value = -max(self._depth_mm, 0.0)

    def measure(self, t_s: float):
        return self._depth_mm, -self.problem.reaction_force_N(self.GROUP, 1)


class _SmoothPunchDriver(_SteppedDriver):
    kind = "smooth_punch"

    def __init__(self, scenario, tagged, law, layout):
        super().__init__(scenario, tagged, law, layout)
        self.profile = self.problem.prescribe(layout.surface, 1)
        self._profile_r_mm = np.abs(self.profile.function_space.tabulate_dof_coordinates()[:, 0])
        self._set_tool(scenario)
        self._depth_mm = 0.0
        self._make_stepper()

    def _set_tool(self, scenario: Scenario) -> None:
        self.tool = make_tool("smooth_punch", radius_mm=scenario.tool.radius_mm)
        self._unit_profile = self.tool.profile_displacement_mm(self._profile_r_mm, 1.0)  # u_y at unit depth

    def update(self, scenario: Scenario, layout: _Layout) -> None:
        super().update(scenario, layout)
        self._set_tool(scenario)

    def update_loads(self, t_s: float) -> None:
        self._depth_mm = self.scenario.loading.tool_depth_mm_at(t_s)
        self.profile.x.array[:] = max(self._depth_mm, 0.0) * self._unit_profile

    def measure(self, t_s: float):
        force = -self.layout.symmetry_factor * self.problem.reaction_force_N(self.layout.surface, 1)
        return self._depth_mm, force


class _ForceDriver(_SteppedDriver):
    kind = "force_pressure"

    def __init__(self, scenario, tagged, law, layout):
        super().__init__(scenario, tagged, law, layout)
        problem, mesh = self.problem, self.problem.mesh
        self.footprint_radius_mm = constant(mesh, scenario.tool.radius_mm)
        x = ufl.SpatialCoordinate(mesh)
        self.footprint = ufl.conditional(ufl.le(abs(x[0]), self.footprint_radius_mm), 1.0, 0.0)
        ds = ufl.Measure("ds", domain=mesh, subdomain_data=tagged.facet_tags,
                         metadata={"quadrature_degree": FOOTPRINT_QUADRATURE_DEGREE})(tagged.facet_tag(layout.surface))
        weight = problem.kinematics.weight
        self._area_form = compile_form(self.footprint * weight * ds, label="footprint_area")
        self._measure_footprint(scenario)
        self.pressure_MPa = constant(mesh, 0.0)
        traction = ufl.as_vector([0.0, -self.pressure_MPa * self.footprint])
        problem.add_residual_term(-ufl.dot(traction, problem.test_displacement) * weight * ds)
        self._applied_form = compile_form(-traction[1] * weight * ds, label="applied_force")
        self._displacement_form = compile_form(-self.footprint * problem.displacement_ufl[1] * weight * ds,
                                               label="footprint_displacement")
        self._make_stepper()

    def _measure_footprint(self, scenario: Scenario) -> None:
        radius = scenario.tool.radius_mm
        self.footprint_radius_mm.value = radius
        self.model_area_mm2 = _sum_over_ranks(self.comm, self._area_form)
        if not self.model_area_mm2 > 0.0:
            raise _error(scenario, "[tool] radius_mm", f"gives a footprint |x| <= {radius:g} mm that no quadrature "
                         f"point of the {self.layout.surface} facets falls into: refine the mesh there", radius)

    def update(self, scenario: Scenario, layout: _Layout) -> None:
        super().update(scenario, layout)
        self._measure_footprint(scenario)

    @property
    def area_mm2(self) -> float:
        """Footprint area of the whole body."""
        return self.layout.symmetry_factor * self.model_area_mm2

    def update_loads(self, t_s: float) -> None:
        self.pressure_MPa.value = self.scenario.loading.value_at(t_s) / self.area_mm2

    def measure(self, t_s: float):
        force = self.layout.symmetry_factor * _sum_over_ranks(self.comm, self._applied_form)
        displacement = _sum_over_ranks(self.comm, self._displacement_form) / self.model_area_mm2
        return displacement, force

    def summary(self, rows: list[dict]) -> dict:
        exact = (math.pi if self.layout.block else 2.0 * self.layout.thickness_mm) * \
            self.scenario.tool.radius_mm ** (2 if self.layout.block else 1)
        return {"footprint_area_mm2": self.area_mm2, "footprint_exact_area_mm2": exact}


# --- the run ----------------------------------------------------------------------------------------------------------

class PreparedRun:
    """Everything of a scenario built and ready to step (meshes, law, tool, boundary conditions, solver)."""

    def __init__(self, scenario: Scenario, comm=MPI.COMM_WORLD, cell_owners=None):
        self.scenario = scenario
        self.comm = comm
        s = scenario
        self._check_supported()
        self.tagged = build_mesh(s, comm, cell_owners)
        self.law = build_law(s, self.tagged)
        self.layout = layout = _Layout(s)
        if s.loading.control == "force":
            self.driver = _ForceDriver(s, self.tagged, self.law, layout)
        elif s.tool.kind in CONTACT_TOOLS:
            self.driver = _ContactDriver(s, self.tagged, self.law, layout)
        elif s.tool.kind == "flat_punch":
            self.driver = _FlatPunchDriver(s, self.tagged, self.law, layout)
        else:
            self.driver = _SmoothPunchDriver(s, self.tagged, self.law, layout)
        self.problem = self.driver.problem
        try:
            self.probe = PointProbe(self.problem, s.output.track_points_mm, "[output] track_points_mm")
        except ValueError as error:
            raise ScenarioError(f"{s.source}: {error}") from None
        self.columns = history_columns(s)
        self.rows: list[dict] = []

    def _check_supported(self) -> None:
        s = self.scenario
        if s.loading.control == "force" and s.tool.kind != "round_probe":
            raise _error(s, "[loading] control = 'force'", "is modelled as a pressure over a round probe's footprint "
                         f"(Kobayashi's load): [tool] kind must be 'round_probe', not {s.tool.kind!r}", "force")
        if s.tool.kind == "flat_punch" and s.geometry.kind != "axisymmetric_block":
            raise _error(s, "[tool] kind = 'flat_punch'", "needs [geometry] kind = 'axisymmetric_block' (the block is "
                         "meshed with a vertex at the punch edge; the slab is not)", "flat_punch")
        if s.has_crack and s.geometry.kind == "plane_slab" and not s.geometry.half:
            raise _error(s, "[fracture] enabled", "needs a crack path, and the full plane_slab has none: set "
                         "[geometry] half = true (the plane crack model) or [fracture] enabled = false", True)
        if s.solver.contact.augmentations > 0 and s.tool.kind not in CONTACT_TOOLS:
            raise _error(s, "[solver.contact] augmentations", "apply to a tool in contact (needle or round_probe); "
                         f"a {s.tool.kind} prescribes the surface's displacement", s.solver.contact.augmentations)
        if s.solver.contact.augmentations > 0 and s.solver.degree > 2:
            raise _error(s, "[solver] degree", "must be 1 or 2 with [solver.contact] augmentations: the augmented "
                         "contact is integrated at the nodes, which are Gauss-Lobatto points only up to degree 2",
                         s.solver.degree)
        if s.geometry.has_inclusion and s.solver.formulation == "mixed":
            raise _error(s, "[solver] formulation", "'mixed' does not support an inclusion (the cellwise law has no "
                         "isochoric/volumetric split)", "mixed")

    def update(self, scenario: Scenario) -> None:
        """Take a scenario that differs from this one only in values the prepared forms hold as Constants or the
        drivers as numbers (see :class:`liverfx.model.Model`): nothing is meshed or compiled. A ScenarioError may
        leave the drivers part-way: the caller updates them back to the previous scenario, as Model does."""
        layout = _Layout(scenario)
        self.driver.update(scenario, layout)
        self.scenario, self.layout = scenario, layout

    @property
    def dofs(self) -> int:
        return self.problem.dofs

    def _on_row(self, row: dict, progress) -> None:
        u = self.probe.displacements_mm()
        for i in range(u.shape[0]):
            ux, uy = point_columns(i)
            row[ux], row[uy] = float(u[i, 0]), float(u[i, 1])
        self.rows.append(row)
        if progress is not None:
            progress(row)

    def run(self, progress: Callable[[dict], None] | None = None,
            checkpointing: Checkpointing | None = None) -> list[dict]:
        """Step through the load history from where the problem is (its start, or a resumed checkpoint); raises
        StepFailedError (``rows`` keeps the steps done) or, with ``checkpointing``, RunInterrupted."""
        times = self.scenario.loading.step_times_s()
        start = float(self.problem.time.value)
        times = times[times > start + 1e-12 * max(1.0, abs(start))]

        def on_row(row):
            self._on_row(row, progress)
            if checkpointing is not None:
                checkpointing.after_step(self)

        self.driver.run(times, on_row)
        return self.rows

    def output_steps_done(self) -> int | None:
        """How many of the load's output steps are done when the last row ends one; None after a row of an
        insertion's substep (near rupture), which is not a state to continue from: the split of its interval
        was decided at the interval's start."""
        return self.driver.output_steps_done(self.rows)

    def save_checkpoint(self, directory) -> Path:
        """The problem, its Stepper and the rows so far to ``directory`` (collective; atomic)."""
        from liverfx.checkpoint import save_checkpoint

        return save_checkpoint(directory, self.problem, stepper=self.driver.stepper,
                               functions=self.driver.checkpoint_functions,
                               extra={"rows": self.rows, "scenario": self.scenario.to_dict(),
                                      "driver": self.driver.checkpoint_state()})

    def resume(self, directory) -> None:
        """Continue from the checkpoint in ``directory``: the same scenario, on as many ranks as saved it; raises
        ValueError naming what differs (liverfx.checkpoint's errors name the file and key)."""
        from liverfx.checkpoint import CheckpointError, load_checkpoint, read_metadata

        found = None
        if self.comm.rank == 0:
            try:
                found = read_metadata(directory)
            except CheckpointError as error:  # shared, so that no rank waits for the others
                found = error
        found = self.comm.bcast(found, root=0)
        if isinstance(found, Exception):
            raise found
        metadata = found
        saved_ranks = metadata.get("num_ranks")
        if saved_ranks != self.comm.size:
            raise ValueError(f"{directory}: the checkpoint was written on {saved_ranks} rank(s); resume it on as "
                             f"many (mpirun -n {saved_ranks}), not {self.comm.size}")
        difference = _scenario_difference(metadata.get("extra", {}).get("scenario"), self.scenario)
        if difference is not None:
            raise ValueError(f"{directory}: the checkpoint is of another scenario than {self.scenario.source} "
                             f"({difference}; resume with the scenario.toml the run wrote)")
        extra = load_checkpoint(directory, self.problem, stepper=self.driver.stepper,
                                functions=self.driver.checkpoint_functions)
        self.driver.restore_checkpoint_state(extra.get("driver"))
        self.rows = [dict(row) for row in extra["rows"]]

    def summary(self, *, status: str, wall_time_s: float, error: str | None = None) -> dict:
        s, rows = self.scenario, self.rows
        forces = [r["force_N"] for r in rows]
        mesh = self.problem.mesh
        tdim = mesh.topology.dim
        summary = {
            "source": s.source, "title": s.title, "status": status,
            **({"error": error} if error is not None else {}),
            "driver": self.driver.kind,
            "peak_force_N": max(forces) if forces else None,
            "final_force_N": forces[-1] if forces else None,
            "final_displacement_mm": rows[-1]["displacement_mm"] if rows else None,
            "final_crack_length_mm": rows[-1]["crack_length_mm"] if rows else None,
            "final_time_s": rows[-1]["time_s"] if rows else None,
            "steps": len(rows), "planned_steps": int(s.loading.num_steps),
            "newton_iterations": int(sum(r["newton_iterations"] for r in rows)),
            # step halvings after a failed solve (the crack loop's release paths halve on their own, uncounted)
            "cutbacks": int(sum(record.cutbacks for record in self.driver.stepper.records)),
            "line_search_fallbacks": int(sum(record.line_search_fallbacks for record in self.driver.stepper.records)),
            # solves SNES gave up on at a residual within round-off of zero (accepted: SNESSolver.solve), since
            # the process started (a resumed run counts from its resume)
            "solves_converged_at_roundoff": self.driver.stepper.solver.timings.converged_at_roundoff,
            "wall_time_s": wall_time_s, "dofs": self.dofs, "ranks": self.comm.size,
            "cells": int(mesh.topology.index_map(tdim).size_global),
            "symmetry_factor": self.layout.symmetry_factor,
            "columns": self.columns,
            **self.driver.summary(rows),
            "scenario": s.to_dict(),
            "provenance": provenance(self.comm),
        }
        if isinstance(self.law, CellwiseLaw):
            summary["inclusion_cells"] = self.law.inner_cells
        return summary


def _scenario_difference(saved, scenario: Scenario) -> str | None:
    """None when the scenario a checkpoint saved is ``scenario``, else the first key that differs. The saved
    table is read again first, so that a key added since the checkpoint was written (which this version fills
    with its default) is no difference."""
    from liverfx.checkpoint import first_difference

    try:
        saved = Scenario.from_dict(saved, source="the checkpoint's scenario").to_dict()
    except ScenarioError as error:
        return str(error)
    found = first_difference(saved, scenario.to_dict(), "scenario")
    return None if found is None else f"{found[0]} = {found[1]!r} in the checkpoint, {found[2]!r} here"


def prepare_run(scenario: Scenario, *, comm=MPI.COMM_WORLD, cell_owners=None) -> PreparedRun:
    """Build a scenario's model without solving (raises ScenarioError for what cannot be built); its mesh on
    ``cell_owners`` when given (the distribution a checkpoint was written on)."""
    return PreparedRun(scenario, comm, cell_owners)


def render_stress_picture(prepared: PreparedRun, path, *, title: str) -> Path:
    """The deformed mesh coloured by the von Mises stress (log scale over percentiles 1-99: a contact tip's
    stress is hundreds of times the field's), with the crack in red and the tool's outline in black; for a contact
    tool a close-up panel of its tip, the crack below it and six tool radii above. Collective; raises
    :class:`liverfx.viz.RenderUnavailable` without pyvista or an off-screen OpenGL."""
    from liverfx import viz

    problem = prepared.problem
    insertion = getattr(prepared.driver, "insertion", None)
    options: dict = {}
    if insertion is not None:
        g = prepared.scenario.geometry
        radius_mm = insertion.tool.shaft_radius_mm
        x_axis, y_offset = (float(v) for v in np.asarray(insertion.contact.offset_mm.value)[:2])
        x_low = problem.mesh.comm.allreduce(float(problem.mesh.geometry.x[:, 0].min(initial=np.inf)), op=MPI.MIN)
        middle = x_low < x_axis - 1e-9  # the tool in the middle of a full slab, not at an axis or symmetry line
        options["tool_outline_mm"] = insertion.contact.tool_outline_mm(
            (x_axis - 2.0 * radius_mm if middle else 0.0, x_axis + 2.0 * radius_mm), 1.1 * g.height_mm)
        crack_path = insertion.crack_path
        crack = crack_path.opened_points_mm() if crack_path is not None else np.zeros((0, 2))
        options["crack_points_mm"] = crack
        tip_y_mm = insertion.contact.tip_y_mm + y_offset
        bottom = min([tip_y_mm, *crack[:, 1]]) - 2.0 * radius_mm
        top = min(tip_y_mm + 6.0 * radius_mm, g.height_mm + radius_mm)
        span = top - bottom  # a square window
        if middle:
            options["close_up_mm"] = (x_axis - 0.5 * span, x_axis + 0.5 * span, bottom, top)
        else:  # at the axis or the symmetry line
            options["close_up_mm"] = (0.0, min(span, g.lateral_half_size_mm), bottom, top)
    return viz.render_deformed(problem.mesh, problem.unknown, problem.von_mises_per_cell_kPa(), path,
                               scalar_name="von Mises (kPa)", title=title, log_scale=True,
                               window_size=(1600, 900) if "close_up_mm" in options else (1200, 900), **options)


def write_fields(problem, path: Path) -> None:
    """The displacement (mm, interpolated to degree 1 so that any XDMF reader draws it) on the reference mesh,
    as XDMF with its HDF5 beside it, both under their final names only once complete."""
    space = _compat.vector_space(problem.mesh, 1)
    displacement = dolfinx.fem.Function(space, name="displacement_mm")
    displacement.interpolate(problem.displacement_function())

    def write(xdmf):
        xdmf.write_mesh(problem.mesh)
        _compat.write_function_xdmf(xdmf, displacement, float(problem.time.value))

    write_xdmf_atomically(path, problem.mesh.comm, write)


def write_outputs(prepared: PreparedRun, summary: dict, out: Path) -> None:
    from liverfx import viz

    comm = prepared.comm
    rows = prepared.rows
    write_csv(out / HISTORY_FILE, prepared.columns, [[r[c] for c in prepared.columns] for r in rows], comm)
    if rows:
        write_fields(prepared.problem, out / FIELDS_FILE)
        summary["fields"] = FIELDS_FILE
        try:
            viz.plot_force_depth(rows, out / PLOT_FILE, title=prepared.scenario.title or prepared.scenario.name,
                                 comm=comm)
            summary["plot"] = PLOT_FILE
        except Exception as error:  # a missing plotting backend must not lose the results
            summary["plot"] = f"not drawn: {error}"
        try:
            render_stress_picture(prepared, out / STRESS_PICTURE_FILE,
                                  title=f"{prepared.scenario.title or prepared.scenario.name} at "
                                  f"{rows[-1]['displacement_mm']:.2f} mm")
            summary["picture"] = STRESS_PICTURE_FILE
        except Exception as error:  # viz.RenderUnavailable, or a failed render: the results stay
            summary["picture"] = f"not rendered: {error}"
    write_json(out / SUMMARY_FILE, summary, comm)


def run_scenario(scenario: Scenario, *, out_dir=None, comm=MPI.COMM_WORLD,
                 progress: Callable[[dict], None] | None = None, checkpoint_every: int = CHECKPOINT_EVERY_STEPS,
                 resume: bool = False) -> RunResult:
    """Run ``scenario`` and write history.csv, summary.json and the pictures to ``out_dir`` (default: the
    scenario's [output] dir). A failed step still writes what was computed, with ``status`` = "failed", and then
    raises :class:`RunFailedError`.

    Every run (punches, force control, insertions) saves its state in ``out_dir``/checkpoint every ``checkpoint_every``
    output steps (0: only on SIGTERM) and on SIGTERM (then ``status`` = "interrupted" and RunFailedError); ``resume``
    continues from that checkpoint (ValueError when there is none to continue or it is of another scenario or
    rank count). A completed run removes its checkpoint."""
    import shutil

    start = time.perf_counter()
    out = Path(comm.bcast(str(out_dir if out_dir is not None else scenario.output.dir), root=0))
    owners = None
    if resume:  # the mesh on the ranks that wrote the checkpoint, so that its partition is found again
        from liverfx.checkpoint import read_cell_owners
        owners = read_cell_owners(out / CHECKPOINT_DIR, comm)
    prepared = prepare_run(scenario, comm=comm, cell_owners=owners)
    if resume:
        prepared.resume(out / CHECKPOINT_DIR)
    checkpointing = Checkpointing(out / CHECKPOINT_DIR, checkpoint_every)
    # before the steps (and only here): a killed run's folder says what ran
    atomic_write_text(out / SCENARIO_FILE, prepared.scenario.to_toml(), comm)
    failure, status, error = None, "completed", None
    try:
        with checkpointing.catching_sigterm():
            prepared.run(progress, checkpointing)
    except Exception as raised:  # a failed step, a stop or a fault of liverfx's own: the steps done are written
        failure, status = raised, "interrupted" if isinstance(raised, RunInterrupted) else "failed"
        error = str(raised) if isinstance(raised, EXPECTED_FAILURES) else f"{type(raised).__name__}: {raised}"
    summary = prepared.summary(status=status, wall_time_s=time.perf_counter() - start, error=error)
    summary["out_dir"] = str(out)
    summary["checkpoint"] = (None if checkpointing.saved_after_steps is None else
                             {"directory": CHECKPOINT_DIR, "after_steps": checkpointing.saved_after_steps})
    if resume:
        summary["resumed"] = True
    write_outputs(prepared, summary, out)
    if status == "completed" and comm.rank == 0:
        shutil.rmtree(out / CHECKPOINT_DIR, ignore_errors=True)
    comm.barrier()
    result = RunResult(rows=prepared.rows, summary=summary, columns=prepared.columns, out_dir=out)
    if failure is not None:
        raise RunFailedError(result, failure) from failure
    return result


def quick_variant(scenario: Scenario, *, time_fraction: float = 0.25, max_steps: int = 8,
                  mesh_factor: float = 2.0) -> Scenario:
    """A smoke-test version of ``scenario`` (``liverfx run --quick``): elements ``mesh_factor`` times larger away from
    the tool path (within the geometry's limits; the refined path, which must resolve the tool, and the regular grids
    are kept), the first ``time_fraction`` of the load history, and at most ``max_steps`` steps."""
    s = scenario.geometry
    changes: dict = {}
    if not (s.coarse or s.structured):
        smallest = min(s.lateral_half_size_mm * (1.0 if s.kind == "axisymmetric_block" else 2.0), s.height_mm)
        size = min(mesh_factor * s.mesh_size_mm, 0.5 * smallest)
        changes["geometry.mesh_size_mm"] = max(size, s.refine_size_mm or 0.0)
    ld = scenario.loading
    end = time_fraction * ld.end_time_s
    times = [t for t in ld.time_s if t < end] + [end]
    steps_before = int(np.count_nonzero(ld.step_times_s() <= end * (1 + 1e-12)))
    changes.update({"loading.time_s": times, "loading.value": [ld.value_at(t) for t in times],
                    "loading.steps": max(1, min(max_steps, steps_before)), "loading.max_step_s": None,
                    "title": (scenario.title + " (quick)").strip()})
    return scenario.with_changes(changes)
