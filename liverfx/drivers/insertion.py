"""A rigid tool pushed into the tissue along -y, with penalty contact, friction and node-release crack advance.

This is the forward model the demos, the scenario runner and (later) the parameter fitting call. It takes plain
data (a TaggedMesh, a law, a tool and frozen settings) and returns rows; it writes no file and prints nothing
unless a ``progress`` callable is given, so it can be re-run hundreds of times from Python.

Each output time: the tool moves to its depth (one Stepper step, cut back as needed), then the crack loop tries
to release the next node of the crack path and keeps every release whose freed energy (plus the surplus since
the last release) pays J x the added area (see :mod:`liverfx.fracture`); which trials it solves, and how
finely, the release controller decides (see :mod:`liverfx.release`). The energy ledger books every (sub)step
(see :mod:`liverfx.energy`).

Sign conventions: depth_mm is the tool's displacement into the tissue (positive along -y) and force_N the force
the tool exerts on the tissue along its motion (positive when it pushes in). Both refer to the whole body: a
half model's forces and energies are multiplied by ``symmetry_factor``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from numbers import Integral
from types import MappingProxyType

import numpy as np
from mpi4py import MPI

import ufl

from liverfx._settings import check_choice, check_integer, check_names, check_real, reject
from liverfx.cohesive import MAX_UPDATES, CohesiveSpec, CohesiveWall
from liverfx.contact import RigidToolContact
from liverfx.energy import EnergyLedger
from liverfx.fracture import CrackPath
from liverfx.kinematics import MODES
from liverfx.problem import FORMULATIONS, SolidProblem
from liverfx.quadrature import QuadratureStore
from liverfx.release import ReleaseController, ReleaseSettings
from liverfx.solve.snes import LINE_SEARCH_TYPES, SolverDivergedError
from liverfx.solve.stepper import Stepper, StepperSnapshot


@dataclass(frozen=True)
class ToolPath:
    """Piecewise-linear depth (mm, into the tissue) in time (s)."""

    time_s: tuple
    depth_mm: tuple

    def __post_init__(self):
        t = np.asarray(self.time_s, dtype=float)
        if t.ndim != 1 or t.size < 2 or np.any(np.diff(t) <= 0):
            raise ValueError(f"tool path: time_s must be at least two increasing values, got {list(t)}")
        if len(self.depth_mm) != t.size:
            raise ValueError(f"tool path: {len(self.depth_mm)} depths for {t.size} times")

    def depth_at(self, t_s: float) -> float:
        return float(np.interp(t_s, self.time_s, self.depth_mm))

    @property
    def end_time_s(self) -> float:
        return float(self.time_s[-1])


@dataclass(frozen=True)
class CrackSpec:
    group: str
    toughness_J_m2: float
    area_per_length_mm: float  # whole body: thickness (plane) or pi d (axisymmetric)
    component: int = 0
    increment_mm: float | None = None  # crack advance per release (None: one vertex)
    precut_mm: float = 0.0  # the path's length cut at the start
    #: the tip cuts the held front when its push along the path reaches J x area_per_length (needs the contact's
    #: push_held_tissue): :meth:`ContactInsertion._cut_loop`
    tip_cuts: bool = False


@dataclass(frozen=True)
class InsertionLayout:
    """The modelled body and where the tool meets it: the kinematics ``mode`` and the thickness of a plane body,
    the tool's tip at ``surface_y_mm`` and its axis at ``tool_axis_x_mm`` at depth 0, the facet groups the tool
    touches, the (facet group, component) pairs held at zero, and how many copies of the body make the whole one
    (2 for a half slab: forces and energies are reported for the whole)."""

    mode: str
    surface_y_mm: float
    contact_groups: tuple[str, ...]
    fixed: tuple[tuple[str, int], ...]
    thickness_mm: float = 1.0
    symmetry_factor: float = 1.0
    tool_axis_x_mm: float = 0.0

    def __post_init__(self):
        check_choice(self, "mode", MODES)
        check_real(self, "surface_y_mm")
        check_names(self, "contact_groups")
        pairs = tuple(tuple(pair) for pair in self.fixed) if isinstance(self.fixed, (list, tuple)) else None
        if pairs is None or not all(len(pair) == 2 and isinstance(pair[0], str) and pair[0]
                                    and isinstance(pair[1], Integral) and pair[1] in (0, 1) for pair in pairs):
            reject(self, "fixed", "a list of (facet group, component 0 or 1) pairs")
        object.__setattr__(self, "fixed", pairs)
        check_real(self, "thickness_mm", positive=True)
        check_real(self, "symmetry_factor", positive=True)
        check_real(self, "tool_axis_x_mm")


@dataclass(frozen=True)
class Discretisation:
    """The finite elements: displacement degree, formulation ("displacement" or "mixed" u-p) and quadrature
    degree (None: :func:`liverfx.problem.default_quadrature_degree`)."""

    degree: int = 2
    formulation: str = "displacement"
    quadrature_degree: int | None = None

    def __post_init__(self):
        check_integer(self, "degree", minimum=1)
        check_choice(self, "formulation", FORMULATIONS)
        check_integer(self, "quadrature_degree", minimum=1, optional=True)


@dataclass(frozen=True)
class ContactSettings:
    """Penalty contact and Coulomb friction between the tool and the tissue.

    The penalty stiffness is ``penalty_factor`` x the law's shear modulus / the smallest cell size, and follows new
    material parameters, unless ``penalty_N_mm3`` gives it. ``penalty_smoothing_mm``: the penetration over which
    the pressure is C1-smoothed (0: plain penalty). Friction acts on ``friction_groups`` (None: every contact
    group; the crack path alone: only its released part), regularised over a slip of ``slip_regularisation_mm``
    (None: 1e-3 x the smallest cell size). ``augmentations`` > 0: an augmented Lagrangian, up to that many Uzawa
    updates of the contact multiplier per solve until no contact node is deeper in the tool than
    ``penetration_tolerance_mm`` (0: the pure penalty, whose penetration is only reported).

    ``push_held_tissue``: the tip meets tissue still held on the crack path as exact contact does, pushing it
    along the path (:class:`liverfx.contact.HeldLine`), instead of through its own distance, whose normal turns
    sideways above the apex so that only the penalty resists the tip passing through the held front. Before
    rupture the force then converges with the penalty and the mesh, and the augmented contact solves past the
    apex; but the energy a release frees under the sharp apex is the penalty's (issue 15, measured on the main
    demo: rupture at 17.1 mm and 2.91 N, 18.0 mm and 3.41 N with the penalty x4, none by 20 mm with the augmented
    contact). The rule that cuts the front comes with it: CrackSpec.tip_cuts. The scenario's
    ``[solver.contact] push_held_tissue``.

    ``penalty_length_mm``: the length the penalty divides the shear modulus by, in place of the smallest cell
    (None). The held line's push is a ring load at one node, so a penalty that stiffens with the mesh concentrates
    it until the solves fail (the main demo with tip_cuts: a plain step diverged at 8 mm on a path refined to
    0.125 mm); the same penalty on every mesh spreads it over the same penetration."""

    penalty_factor: float = 100.0
    penalty_N_mm3: float | None = None
    #: the length the penalty divides the shear modulus by (None: the mesh's smallest cell diameter)
    penalty_length_mm: float | None = None
    penalty_smoothing_mm: float = 0.0
    friction_coefficient: float = 0.0
    slip_regularisation_mm: float | None = None
    friction_groups: tuple[str, ...] | None = None
    augmentations: int = 0
    penetration_tolerance_mm: float = 0.01
    push_held_tissue: bool = False

    def __post_init__(self):
        check_real(self, "penalty_factor", positive=True)
        check_real(self, "penalty_N_mm3", positive=True, optional=True)
        check_real(self, "penalty_length_mm", positive=True, optional=True)
        check_real(self, "penalty_smoothing_mm", minimum=0.0)
        check_integer(self, "augmentations", minimum=0)
        check_real(self, "penetration_tolerance_mm", positive=True)
        check_choice(self, "push_held_tissue", (False, True))
        check_real(self, "friction_coefficient", minimum=0.0)
        check_real(self, "slip_regularisation_mm", positive=True, optional=True)
        check_names(self, "friction_groups", optional=True)


#: PETSc options of the insertion's Newton solver unless SolverSettings.petsc_options sets them. Backtracking: a
#: full Newton step can carry surface nodes past a narrow tool's tip, where the nearest face of the tool is its
#: side and the penalty pushes them sideways, out of contact (measured on the in vivo slab with the 1.47 mm probe:
#: the force fell to zero at 0.75 mm depth with the basic line search); "bt" keeps the iterate on the near side. Contact active-set changes (and a
#: release's sudden opening) slow Newton down near the end; 50 iterations instead of 25 let release paths on fine
#: meshes finish (measured at h = 0.25 mm).
INSERTION_SNES_DEFAULTS = {"snes_linesearch_type": "bt", "snes_max_it": 50}


@dataclass(frozen=True)
class SolverSettings:
    """PETSc options of the Newton solver (names without the leading '-', over ``INSERTION_SNES_DEFAULTS``), the
    step halvings allowed before a step fails and the line search a step's failed line search is tried again
    with before that (``liverfx.solve.stepper.Stepper``'s fallback_line_search; None: cut back at once)."""

    petsc_options: Mapping[str, object] = field(default_factory=dict)
    max_cutbacks: int = 8
    fallback_line_search: str | None = None

    def __post_init__(self):
        options = self.petsc_options
        if not (isinstance(options, Mapping)
                and all(isinstance(key, str) and key and not key.startswith("-") for key in options)):
            reject(self, "petsc_options", "a mapping of PETSc option names (without the leading '-') to values")
        object.__setattr__(self, "petsc_options", MappingProxyType(dict(options)))
        check_integer(self, "max_cutbacks", minimum=0)
        check_choice(self, "fallback_line_search", (None, *LINE_SEARCH_TYPES))

    def options_with_defaults(self) -> dict:
        return {**INSERTION_SNES_DEFAULTS, **self.petsc_options}


@dataclass(frozen=True)
class _ReleasePath:
    """A solved, uncommitted release path: what undoes it, its Newton iterations, the energy it freed (whole
    body), that energy as one trapezoid from its start to its end, and its substeps."""

    crack_token: tuple
    snapshot: StepperSnapshot
    newton_iterations: int
    freed_Nmm: float
    one_trapezoid_Nmm: float
    substeps: int


#: An output interval that starts without contact is split into this many steps (contact may start inside it).
FIRST_INTERVAL_SUBSTEPS = 8

#: A converged state with the tissue deeper inside the tool than this fraction of the tool's radius is refused.
PASS_THROUGH_FRACTION = 0.5
#: How often a release path's substep may be halved when its solve diverges.
MAX_RELEASE_HALVINGS = 8
#: With CrackSpec.tip_cuts a step is split where the push on the held front is predicted to reach the cutting
#: force (from its rate over the last step without a release): substeps approach the crossing, each going
#: CUT_APPROACH_SHARE of the predicted time to it (their rows hold the force's rise to its peak before the cut),
#: until it is within CUT_CROSSING_SPAN of the interval; the next substep ends CUT_TIME_MARGIN of that time
#: beyond it, and cuts. The cut and the peak before it are so located to a small fraction of a step instead of
#: to a whole one. At most MAX_CUT_SUBSTEPS substeps per step. A crossing predicted up to CUT_LOOKAHEAD intervals
#: ahead is approached too (a substep to CUT_APPROACH_SHARE of the interval at most): the prediction is linear and
#: the push rises faster than that before a cut, so a crossing predicted just past the interval's end is often in
#: it, and its peak would be lost in the row after the cut.
CUT_LOOKAHEAD = 1.5
CUT_APPROACH_SHARE = 0.9
CUT_CROSSING_SPAN = 0.05
CUT_TIME_MARGIN = 0.02
MAX_CUT_SUBSTEPS = 6
#: The same for the one-substep estimate that screens a release: fewer. A failed estimate ends the step's trials
#: as a failed path does, and each halving of a diverging solve costs up to snes_max_it Newton iterations (one
#: estimate of the default demo once cost 438 so, through all 8). Estimates that converged after halving needed
#: 1 (the plane crack verification, twice) and 3 (the 2 mm needle trend, once); with none, the needle's step lost
#: its release and the plane crack's mean penetration force moved 2.7 %.
MAX_ESTIMATE_HALVINGS = 3


class ContactInsertion:
    """Tool ``tool`` (signed distance in the reference frame) pushed into ``tagged`` along -y, the body laid out
    by ``layout``; a crack along ``crack`` (released node by node) or ``cohesive`` (held by a cohesive law) when
    given."""

    def __init__(self, tagged, law, tool, layout: InsertionLayout, *, crack: CrackSpec | None = None,
                 cohesive: CohesiveSpec | None = None, discretisation: Discretisation = Discretisation(),
                 contact: ContactSettings = ContactSettings(),
                 solver: SolverSettings = SolverSettings(), release: ReleaseSettings = ReleaseSettings()):
        self.tagged, self.law, self.tool, self.layout = tagged, law, tool, layout
        self.problem = problem = SolidProblem(tagged, layout.mode, law, thickness_mm=layout.thickness_mm,
                                              degree=discretisation.degree, formulation=discretisation.formulation,
                                              quadrature_degree=discretisation.quadrature_degree)
        for group, component in layout.fixed:
            problem.fix(group, component)
        if crack is not None and cohesive is not None:
            raise ValueError("insertion: a crack path is either released node by node (crack) or held by a "
                             "cohesive law (cohesive), not both")
        self.crack = None
        #: the crack path held by a cohesive law (liverfx.cohesive), or None
        self.cohesive = None if cohesive is None else CohesiveWall(
            problem, cohesive.group, toughness_J_m2=cohesive.toughness_J_m2,
            area_per_length_mm=cohesive.area_per_length_mm, critical_opening_mm=cohesive.critical_opening_mm,
            elastic_opening_fraction=cohesive.elastic_opening_fraction, symmetry_factor=layout.symmetry_factor,
            component=cohesive.component, precut_mm=cohesive.precut_mm)
        #: with a cohesive path the penalty is this many times the law's initial stiffness (on the free surface too:
        #: with the file's softer penalty there, the main demo's solves stalled at 3.9 mm where the cone meets the
        #: channel's mouth)
        self.cohesive_stiffness_ratio = None if cohesive is None else float(cohesive.contact_stiffness_ratio)
        #: and its pressure is smoothed over this many times its penetration at the law's strength
        self.cohesive_smoothing_ratio = None if cohesive is None else float(cohesive.contact_smoothing_ratio)
        if cohesive is not None and contact.penalty_smoothing_mm > 0:
            raise ValueError("insertion: with a cohesive path the contact's smoothing is "
                             "CohesiveSpec.contact_smoothing_ratio x its penetration at the law's strength: leave "
                             f"ContactSettings.penalty_smoothing_mm at 0 (got {contact.penalty_smoothing_mm:g})")
        if crack is not None:
            self.crack = CrackPath(problem, crack.group, toughness_J_m2=crack.toughness_J_m2,
                                   area_per_length_mm=crack.area_per_length_mm, component=crack.component,
                                   symmetry_factor=layout.symmetry_factor, increment_mm=crack.increment_mm,
                                   precut_mm=crack.precut_mm)
        self.cell_size_mm = size = self.smallest_cell_size_mm()
        #: ContactSettings.penalty_length_mm: a fixed length for the penalty, or None for the smallest cell
        self.fixed_penalty_length_mm = contact.penalty_length_mm
        #: the penalty follows the law's shear modulus (see :meth:`update_penalty`) unless given in N/mm^3
        self.penalty_factor = None if contact.penalty_N_mm3 is not None else contact.penalty_factor
        self.penalty_N_mm3 = float(contact.penalty_N_mm3 if self.penalty_factor is None
                                   else self.penalty_factor * law.shear_modulus_MPa / self.penalty_length_mm)
        if self.cohesive is not None:
            self.penalty_N_mm3 = self._cohesive_penalty_N_mm3()
        # Shaft friction on the crack path acts on its released part only: the faces the tool slides along.
        path = self.crack_path
        friction_on_crack_only = path is not None and contact.friction_groups == (path.group,)
        friction_mask = None
        if friction_on_crack_only:
            friction_mask = self.crack.released_indicator if self.crack is not None else self.cohesive.opened_indicator
        self.contact = RigidToolContact(
            problem, tool, layout.contact_groups, penalty_N_mm3=self.penalty_N_mm3,
            initial_offset_mm=(layout.tool_axis_x_mm, 0.0),
            friction_groups=None if contact.friction_groups is None else list(contact.friction_groups),
            penalty_smoothing_mm=(contact.penalty_smoothing_mm if self.cohesive is None
                                  else self._cohesive_smoothing_mm()),
            friction_mask=friction_mask,
            friction_coefficient=contact.friction_coefficient,
            slip_regularisation_mm=(1e-3 * size if contact.slip_regularisation_mm is None
                                    else contact.slip_regularisation_mm),
            tip_y_mm=layout.surface_y_mm, augmented=contact.augmentations > 0,
            penetration_tolerance_mm=contact.penetration_tolerance_mm,
            held_line=self.crack.held_line() if self.crack is not None and contact.push_held_tissue else None)
        self.ledger = EnergyLedger(problem, contact=self.contact, tool_force_N=self._model_force_N,
                                   tool_depth_mm=self._depth_mm, symmetry_factor=layout.symmetry_factor)
        self.path: ToolPath | None = None
        updated = ([self.contact] if self.contact.augmented else []) + ([self.cohesive] if self.cohesive else [])
        self.stepper = Stepper(problem, update_loads=self._move_tool, solver_options=solver.options_with_defaults(),
                               max_cutbacks=solver.max_cutbacks, fallback_line_search=solver.fallback_line_search,
                               on_commit=[self.ledger.commit],
                               states=[self.contact] + ([self.cohesive] if self.cohesive else []),
                               augmented=updated or None,
                               max_augmentations=max(contact.augmentations, MAX_UPDATES if self.cohesive else 0),
                               update_observers=[self.ledger] if self.cohesive else None)
        if self.crack is None:  # with a crack, released wall nodes start inside the tool by design (r0 < R)
            self.stepper.acceptance_checks.append(self._tissue_outside_the_tool)
        if self.crack is not None:
            self.crack.attach([problem.bcs, self.stepper.solver.bcs])
        self.tip_cuts = crack is not None and crack.tip_cuts
        if self.tip_cuts and self.contact.held_line is None:
            raise ValueError("insertion: crack.tip_cuts cuts the held front by the tip's push on it: it needs "
                             "contact.push_held_tissue")
        self.release_controller = ReleaseController(release)
        #: Release paths that did not converge (time, front, solver message): reported, never silent.
        self.release_failures: list[dict] = []
        self.rows: list[dict] = []
        #: output times reached (a row may also end a substep near rupture: ``last_row_ends_output_step``)
        self.output_steps_done, self.last_row_ends_output_step = 0, True
        self.timings = {"crack_loop_s": 0.0, "steps_s": 0.0}
        self._reset_push_record()
        #: the solver's Newton iterations when the last row was written: a row counts every iteration since,
        #: those of failed solves and of trial releases undone included
        self._iterations_at_last_row = self.stepper.solver.timings.newton_iterations

    def _tissue_outside_the_tool(self) -> str | None:
        """A converged state with tissue deeper inside the tool than PASS_THROUGH_FRACTION of its radius is the
        wrong branch: the surface has slipped around the tool (seen with a round probe on a coarse mesh, where the
        force then fell to zero with the probe 3 mm inside the tissue's surface). A penalty's penetration is a
        small fraction of the radius. Not applied with a crack path: its released nodes, on the channel wall r0 < R
        or on the axis, start up to R inside the tool and are pushed out by the contact over the release."""
        depth, radius = self.contact.max_penetration_mm(), self.tool.shaft_radius_mm
        if depth > PASS_THROUGH_FRACTION * radius:
            return (f"the tissue's surface is {depth:.3g} mm inside the tool (radius {radius:g} mm): it has passed "
                    "around the tool instead of being pushed by it (refine the mesh where the tool enters, or "
                    "shorten the steps)")
        return None

    @property
    def crack_path(self):
        """The crack path's model: released node by node (:attr:`crack`) or held by a cohesive law
        (:attr:`cohesive`); None without a crack path."""
        return self.crack if self.crack is not None else self.cohesive

    @property
    def penalty_length_mm(self) -> float:
        """The length the penalty divides the shear modulus by: the fixed one, or the smallest cell."""
        return self.cell_size_mm if self.fixed_penalty_length_mm is None else float(self.fixed_penalty_length_mm)

    def _cohesive_penalty_N_mm3(self) -> float:
        return self.cohesive_stiffness_ratio * self.cohesive.law.initial_stiffness_N_mm3

    def _cohesive_smoothing_mm(self) -> float:
        """The smoothing length: cohesive_smoothing_ratio x the penetration at which the penalty presses with the
        law's strength (delta_0 / cohesive_stiffness_ratio)."""
        return self.cohesive_smoothing_ratio * self.cohesive.law.elastic_opening_mm / self.cohesive_stiffness_ratio

    def update_penalty(self) -> None:
        """Penalty stiffness = penalty_factor x the law's current shear modulus / penalty_length_mm: a derived
        quantity that follows new material parameters (a penalty given in N/mm^3 stays as it is). With a cohesive
        path it is the cohesive law's initial stiffness x cohesive_stiffness_ratio, which follows the toughness,
        smoothed over cohesive_smoothing_ratio x its penetration at the law's strength."""
        if self.cohesive is not None:
            self.penalty_N_mm3 = self._cohesive_penalty_N_mm3()
            self.contact.penalty.value = self.penalty_N_mm3
            self.contact.set_penalty_smoothing_mm(self._cohesive_smoothing_mm())
        elif self.penalty_factor is not None:
            self.penalty_N_mm3 = self.penalty_factor * self.law.shear_modulus_MPa / self.penalty_length_mm
            self.contact.penalty.value = self.penalty_N_mm3

    def reset(self) -> None:
        """Back to the start of an insertion: tool out, crack closed, no work booked, no trials remembered.
        The caller zeroes the unknown and the quadrature store first (:meth:`liverfx.model.Model.reset`)."""
        self.update_penalty()
        self.stepper.reset()  # the law's state and the contact's slip reference, time 0
        if self.crack is not None:
            self.crack.reset()
        self.ledger.reset()
        self.path = None
        self.release_failures = []
        self.rows = []
        self.output_steps_done, self.last_row_ends_output_step = 0, True
        self.timings = {"crack_loop_s": 0.0, "steps_s": 0.0}
        self._reset_push_record()
        self.release_controller.reset()
        self._iterations_at_last_row = self.stepper.solver.timings.newton_iterations

    # -- checkpoints -----------------------------------------------------------------------------------------
    @property
    def checkpoint_functions(self) -> dict:
        """The fields of the insertion's own that a checkpoint saves beside the problem's."""
        functions = {"contact_committed_state": self.contact.previous_state}
        if self.cohesive is not None:
            functions["cohesive_max_opening"] = self.cohesive.max_opening
        if self.contact.augmented:
            functions["contact_multiplier"] = self.contact.multiplier
        return functions

    def checkpoint_state(self) -> dict:
        """Everything else the insertion carries between output steps (JSON): rows, the crack, the energy
        books, the release controller's memory, the tool's position. Only between steps."""
        if not self.last_row_ends_output_step:
            raise RuntimeError("insertion: the last row ends a substep; checkpoint at an output step")
        return {"rows": self.rows, "output_steps_done": self.output_steps_done,
                "release_failures": self.release_failures, "timings": dict(self.timings),
                "pending_iterations": self._iterations_since_last_row(), "last_dt_s": getattr(self, "_last_dt", None),
                "contact": self.contact.checkpoint_state(),
                "crack": None if self.crack is None else self.crack.checkpoint_state(),
                "ledger": self.ledger.checkpoint_state(),
                "release_controller": self.release_controller.checkpoint_state(),
                "push_record": {"last": self._last_push, "rate_N_s": self._push_rate_N_s}}

    def restore_checkpoint_state(self, state: dict) -> None:
        """Continue from :meth:`checkpoint_state`, once the problem and :attr:`checkpoint_functions` are
        restored (:func:`liverfx.checkpoint.load_checkpoint`)."""
        if (state["crack"] is None) != (self.crack is None):
            raise ValueError("insertion: the checkpoint's crack and this insertion's differ (one has none)")
        self.contact.restore_checkpoint_state(state["contact"])
        if self.cohesive is not None:
            self.cohesive.history_restored()
        if self.crack is not None:
            self.crack.restore_checkpoint_state(state["crack"])
        self.ledger.restore_checkpoint_state(state["ledger"])  # measured with the tool and crack restored
        self.release_controller.restore_checkpoint_state(state["release_controller"])
        self.rows = [dict(r) for r in state["rows"]]
        self.output_steps_done, self.last_row_ends_output_step = int(state["output_steps_done"]), True
        self.release_failures = [dict(f) for f in state["release_failures"]]
        self.timings = dict(state["timings"])
        self._iterations_at_last_row = self.stepper.solver.timings.newton_iterations - int(state["pending_iterations"])
        if state["last_dt_s"] is not None:
            self._last_dt = float(state["last_dt_s"])
        record = state.get("push_record", {"last": None, "rate_N_s": None})  # none in an older checkpoint
        self._last_push = None if record["last"] is None else tuple(record["last"])
        self._push_rate_N_s = record["rate_N_s"]

    # -- helpers ---------------------------------------------------------------------------------------------
    def smallest_cell_size_mm(self) -> float:
        mesh = self.problem.mesh
        store = QuadratureStore(mesh, 1)  # one point per cell
        sizes = store.evaluate(store.compile(ufl.CellDiameter(mesh)), store.field("cell_diameter"))
        local = float(np.min(sizes)) if sizes.size else math.inf
        return mesh.comm.allreduce(local, op=MPI.MIN)

    def _depth_mm(self) -> float:
        return -float(self.contact.offset_mm.value[1])

    def _model_force_N(self) -> float:
        return -float(self.contact.force_on_body_N()[1])

    def _move_tool(self, t_s: float) -> None:
        if self.path is not None:
            self.contact.move_to([self.layout.tool_axis_x_mm, -self.path.depth_at(t_s)])

    # -- running ---------------------------------------------------------------------------------------------
    def _iterations_since_last_row(self) -> int:
        return self.stepper.solver.timings.newton_iterations - self._iterations_at_last_row

    def row(self, t_s: float, newton_iterations: int) -> dict:
        energies = self.ledger.scaled()
        crack, cohesive = self.crack, self.cohesive
        length_mm, released, fracture_Nmm = 0.0, 0, 0.0
        if crack is not None:
            length_mm, released, fracture_Nmm = crack.crack_length_mm, crack.released_nodes, crack.fracture_energy_Nmm
        elif cohesive is not None:
            length_mm, released = cohesive.opened_length_mm(), cohesive.opened_stations()
            fracture_Nmm = cohesive.dissipated_Nmm()
        return {
            "time_s": t_s,
            "depth_mm": self._depth_mm(),
            "force_N": self.layout.symmetry_factor * self._model_force_N(),
            "crack_length_mm": length_mm,
            "released_nodes": released,
            "newton_iterations": newton_iterations,
            "max_penetration_mm": self.contact.max_penetration_mm(),
            **energies,
            "fracture_energy_Nmm": fracture_Nmm,
            "trial_release_ratio": self.release_controller.last_trial.ratio,
            # Relative to the tool's work, as the acceptance criterion states it.
            "energy_balance_rel_error": abs(energies["balance_error_Nmm"]) / abs(energies["tool_work_Nmm"])
            if energies["tool_work_Nmm"] != 0 else 0.0,
        }

    def _begin_release(self):
        """Free the next station and start an uncommitted path at the committed state: (crack token, stepper
        snapshot, the owned nodal forces that keep that state in equilibrium once the station is free). Those
        forces are the held condition's reaction and, with ``push_held_tissue``, the held line's push, which
        moves on with the front (:meth:`liverfx.energy.EnergyLedger.release_load_N`): relaxed together along the
        path, the station is let go without a jump."""
        snapshot = self.stepper.snapshot()
        self.ledger.begin_path()
        pushes = self.contact.held_line is not None
        if pushes:
            push_before_N = self.contact.normal_forces_N()
            penalty_before_Nmm = self.ledger.state_penalty_energy_Nmm()
        crack_token = self.crack.release_next()
        try:
            change_N = None
            if pushes:
                change_N = self.contact.normal_forces_N() - push_before_N
                self.ledger.model_changed(change_N, penalty_before_Nmm)
            load_N = self.ledger.release_load_N(self.crack.dofs_released_since(crack_token), change_N)
        except BaseException:
            self._undo_release(crack_token, snapshot)
            raise
        return crack_token, snapshot, load_N

    def _release(self, dt_release: float, substeps: int,
                 max_halvings: int = MAX_RELEASE_HALVINGS) -> _ReleasePath | None:
        """Release the next node: its reaction relaxes to zero over substeps of one uncommitted solve path, so
        the freed energy is integrated along the way; a substep whose solve diverges is halved up to
        ``max_halvings`` times. Returns the path, or None if it did not converge (recorded)."""
        crack, stepper, ledger, solver = self.crack, self.stepper, self.ledger, self.stepper.solver
        crack_token, snapshot, load_N = self._begin_release()
        iterations, fraction, step = 0, 0.0, 1.0 / substeps
        halvings = 0
        try:
            while fraction < 1.0 - 1e-12:
                trial_fraction = min(1.0, fraction + step)
                solver.set_extra_load(load_N, scale=1.0 - trial_fraction)
                try:
                    iterations += stepper.attempt_or_fall_back(snapshot.time_s, trial_fraction * dt_release)[0]
                except SolverDivergedError as failure:
                    iterations += failure.iterations
                    halvings += 1
                    if halvings > max_halvings:
                        raise
                    step *= 0.5
                    continue
                fraction = trial_fraction
                ledger.path_step()
        except SolverDivergedError as failure:
            self.release_failures.append({"time_s": snapshot.time_s, "front_y_mm": crack.front_y_mm,
                                          "error": str(failure)})
            self._undo_release(crack_token, snapshot)
            return None
        finally:
            solver.clear_extra_load()
        return _ReleasePath(crack_token, snapshot, iterations, ledger.path_release_energy_Nmm(),
                            ledger.path_one_trapezoid_release_energy_Nmm(), substeps)

    def _undo_release(self, crack_token, snapshot: StepperSnapshot) -> None:
        """Roll back a solved (uncommitted) release path: ledger, solution and law state, held condition."""
        self.ledger.discard_path()
        self.stepper.reject(snapshot)
        self.crack.undo(crack_token)

    def cut_force_N(self) -> float:
        """The push on the held front at which the tip cuts it (whole body): J x the crack area per mm."""
        return self.crack.cost_per_length_N

    def held_push_N(self) -> float:
        """The tip's push along the crack path on the tissue held on it (whole body, N)."""
        return self.layout.symmetry_factor * self.contact.held_push_N()

    def _accept_release(self, path: _ReleasePath, available_Nmm: float, cost_Nmm: float,
                        cut_push_N: float | None = None) -> None:
        self.stepper.accept(path.snapshot, newton_iterations=path.newton_iterations)
        self.ledger.book_release(path.freed_Nmm)
        self.crack.record(freed=path.freed_Nmm, available=available_Nmm, cost=cost_Nmm, time_s=self.stepper.time_s,
                          depth_mm=self._depth_mm(), path_substeps=path.substeps, cut_push_N=cut_push_N)

    def _cut_loop(self, dt_release: float) -> None:
        """The tip cuts the held front while its push along the path is at least :meth:`cut_force_N`, the steady
        cutting force (Okamura 2004's cutting term, constant for a needle and a tissue): moving on into uncut
        tissue by da, the tip does the push's work over da and opens J x area_per_length x da of crack. Each cut
        is the next station's release path, its freed energy booked as any release's; a cut frees about half its
        cost, and nothing pays the rest (docs/theory.md, section 5, "What a cut dissipates"). The sharp tip's
        push on the held path is a ring load (the cone meets the path's line at one point), so the penalty must
        not stiffen with the mesh here: ContactSettings.penalty_length_mm.

        A cut's path is always solved in the full ``release_substeps``: its decision needs no estimate, and its
        freed energy goes into the ledger, which the coarse paths' tolerance (a share of the cost, enough for a
        decision) left open by 1.2 % of the tool work for the 4 mm needle (0.15 % with the full paths)."""
        crack, full = self.crack, self.release_controller.settings.release_substeps
        for _ in range(self.release_controller.settings.max_releases_per_step):
            if crack.exhausted:
                break
            push_N = self.held_push_N()
            if push_N < self.cut_force_N():
                break
            path = self._release(dt_release, substeps=full)
            if path is None:
                break
            _, available, cost = crack.decide(path.freed_Nmm)
            self._accept_release(path, available, cost, cut_push_N=push_N)

    def _crack_loop(self, t_s: float) -> None:
        """Cut while the tip's push pays for it (with ``tip_cuts``), then release nodes while the energy pays for
        them."""
        crack, stepper, control = self.crack, self.stepper, self.release_controller
        dt_release = control.release_duration_s(self._last_dt)
        if self.tip_cuts:
            self._cut_loop(dt_release)
        for _ in range(control.settings.max_releases_per_step):
            if crack.exhausted:
                break
            if control.skip_trial(stepper.time_s, crack.released_nodes):
                break
            estimated = control.prescreens and control.estimate_needed(
                stepper.time_s, crack.surplus_Nmm, crack.cost_of_next_Nmm())
            if estimated:
                # One-substep estimate first (cheap); the full relaxation path only when it may pay.
                trial = self._release(dt_release, substeps=1, max_halvings=MAX_ESTIMATE_HALVINGS)
                if trial is None:
                    break
                self._undo_release(trial.crack_token, trial.snapshot)
                if not control.estimate_may_pay(t_s, trial.freed_Nmm, crack.surplus_Nmm, crack.cost_of_next_Nmm()):
                    break
            path = self._solve_release_path(dt_release)
            if path is None:
                break
            control.record_path(t_s, path.freed_Nmm, path.substeps, estimated=estimated,
                                one_trapezoid_Nmm=path.one_trapezoid_Nmm, cost_Nmm=crack.trial_cost_Nmm())
            accept, available, cost = crack.decide(path.freed_Nmm)
            control.record_decision(path.freed_Nmm, available, cost)
            if not accept:
                self._undo_release(path.crack_token, path.snapshot)
                break
            self._accept_release(path, available, cost)
            control.record_release(path.freed_Nmm)

    def _solve_release_path(self, dt_release: float) -> _ReleasePath | None:
        """The next node's release path (None if it failed), solved in the release controller's substeps until
        it keeps one."""
        control = self.release_controller
        reference = None  # the previous level's (energy, substeps)
        for substeps in control.path_substeps():
            path = self._release(dt_release, substeps=substeps)
            if path is None:
                return None
            reference_Nmm, reference_substeps = reference or (path.one_trapezoid_Nmm, 1)
            if control.keeps_path(substeps, path.freed_Nmm, reference_Nmm, reference_substeps,
                                  self.crack.trial_cost_Nmm()):
                return path
            reference = (path.freed_Nmm, substeps)
            self._undo_release(path.crack_token, path.snapshot)

    # -- cutting: the steps split where the push reaches the cutting force ------------------------------------
    def _reset_push_record(self) -> None:
        #: (time, push on the held front, released nodes) after the last crack loop, and the push's rate (N/s)
        #: over the last step without a release
        self._last_push, self._push_rate_N_s = None, None

    def _record_push(self) -> None:
        t, push, nodes = self.stepper.time_s, self.held_push_N(), self.crack.released_nodes
        last = self._last_push
        if last is not None and last[2] == nodes and t > last[0]:
            self._push_rate_N_s = (push - last[1]) / (t - last[0])
        self._last_push = (t, push, nodes)

    def predicted_cut_time_s(self, t_end_s: float) -> float | None:
        """The time before ``t_end_s`` at which the push on the held front reaches the cutting force, from its
        rate over the last step without a release (the rise after a cut is taken to be the last one's); None
        when it is not reached within CUT_LOOKAHEAD times the interval to ``t_end_s``."""
        if self._last_push is None or not (self._push_rate_N_s or 0.0) > 0.0:
            return None
        now, push, _ = self._last_push
        if abs(now - self.stepper.time_s) > 1e-12 * max(1.0, abs(now)) or push >= self.cut_force_N():
            return None
        t_cut = now + (self.cut_force_N() - push) / self._push_rate_N_s
        return t_cut if t_cut < now + CUT_LOOKAHEAD * (t_end_s - now) else None

    def _cut_substep_end_s(self, t_end_s: float) -> float | None:
        """Where the next substep towards a cut predicted near ``t_end_s`` ends, or None (see CUT_APPROACH_SHARE)."""
        t_cut = self.predicted_cut_time_s(t_end_s)
        if t_cut is None:
            return None
        now = self.stepper.time_s
        span, to_cut = t_end_s - now, t_cut - now
        if to_cut < CUT_CROSSING_SPAN * span:
            t_sub = now + (1.0 + CUT_TIME_MARGIN) * to_cut
        else:
            t_sub = now + min(CUT_APPROACH_SHARE * to_cut, CUT_APPROACH_SHARE * span)
        return t_sub if t_sub < t_end_s - 1e-3 * span else None

    def _advance(self, t: float, progress, ends_output_step: bool) -> None:
        """A step to ``t`` and its row; with ``tip_cuts``, the substeps towards a cut before it first."""
        if self.tip_cuts:
            for _ in range(MAX_CUT_SUBSTEPS):
                t_sub = self._cut_substep_end_s(float(t))
                if t_sub is None:
                    break
                self._step_and_row(t_sub, progress, ends_output_step=False)
        self._step_and_row(t, progress, ends_output_step)

    def _step_and_row(self, t: float, progress, ends_output_step: bool) -> None:
        start = time.perf_counter()
        self._last_dt = float(t) - self.stepper.time_s
        self.stepper.step_to(float(t))
        self.timings["steps_s"] += time.perf_counter() - start
        if self.crack is not None:
            start = time.perf_counter()
            self._crack_loop(float(t))
            self.timings["crack_loop_s"] += time.perf_counter() - start
            self.release_controller.close_step(float(t))
            if self.tip_cuts:
                self._record_push()
        row = self.row(self.stepper.time_s, self._iterations_since_last_row())
        self._iterations_at_last_row = self.stepper.solver.timings.newton_iterations
        self.rows.append(row)
        self.output_steps_done += ends_output_step
        self.last_row_ends_output_step = ends_output_step
        if progress is not None:
            progress(row)

    def run(self, path: ToolPath, times_s, progress=None) -> list[dict]:
        """Follow ``path`` through the output times ``times_s`` (increasing, after the current time); returns
        one row per output time plus one per extra substep taken near rupture.

        An interval that starts without contact is split into ``FIRST_INTERVAL_SUBSTEPS`` steps (the number
        :func:`~liverfx.drivers.run.smallest_step_s` reads too): contact may start there and the force grows
        like depth^2 or faster, which the trapezoidal tool work would get wrong by tens of percent. Before the
        first rupture, intervals are split so that the release ratio grows by at most ``ratio_step`` per substep
        (see :meth:`liverfx.release.ReleaseController.interval_substeps`)."""
        self.path = path
        for t in times_s:
            t_previous = self.stepper.time_s
            untouched = not self.rows or abs(self.rows[-1]["force_N"]) < 1e-12
            if untouched:
                start = time.perf_counter()
                for t_sub in np.linspace(t_previous, float(t), FIRST_INTERVAL_SUBSTEPS + 1)[1:-1]:
                    self.stepper.step_to(float(t_sub))
                self.timings["steps_s"] += time.perf_counter() - start
            pieces = 1 if self.crack is None else self.release_controller.interval_substeps(
                float(t), self.crack.released_nodes)
            for t_sub in np.linspace(self.stepper.time_s, float(t), pieces + 1)[1:-1]:
                self._advance(float(t_sub), progress, ends_output_step=False)
                if self.crack.released_nodes > 0:
                    break
            self._advance(float(t), progress, ends_output_step=True)
        return self.rows
