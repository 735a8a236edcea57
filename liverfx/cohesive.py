"""A cohesive crack along a straight path: the path's face held by a traction-separation law that the tool opens.

The node-release crack (:mod:`liverfx.fracture`) holds the path rigidly until a release, and a sharp tip wedged
against that rigid line carries a ring load whose energy the contact penalty sets: the node-release demo's peak
force moves +37 % with the penalty x 4 (issue 15). Here the path's dofs are free and the face is held by a bilinear
cohesive law in its normal opening :math:`\\delta` (the face's displacement normal to the path, mm): the traction
rises linearly to :math:`\\sigma_c` at :math:`\\delta_0`, falls linearly to zero at the critical opening
:math:`\\delta_c`, and unloads towards the origin along the secant; closing (:math:`\\delta<0`) meets the
initial stiffness, undamaged. Opening a unit of face area to :math:`\\delta_c` dissipates the area under the
curve, :math:`G_{\\text{face}}=\\sigma_c\\delta_c/2`, chosen so that the whole body dissipates
:math:`\\mathcal J` times Gokgol's crack area: :math:`G_{\\text{face}}=\\mathcal J A'/(s_f\\,a')` with
:math:`A'` the crack area per mm (pi d, or the thickness), :math:`a'` the modelled face's area per mm
(:math:`2\\pi r_0` on the channel wall, the thickness on the half slab's symmetry line) and :math:`s_f` the
symmetry factor. A cone sliding past the wall opens it by its own radius, so the process zone spans
:math:`\\delta_c/\\tan(\\text{half angle})` of path, which a mesh resolves; the contact penalty is set from the
cohesive stiffness, so its penetration is a fixed small share of :math:`\\delta_0` on every mesh.

The damage (the largest opening so far, :attr:`CohesiveWall.max_opening`, nodal on the path) is irreversible.
Within a solve it is held fixed and the traction is the secant's, :math:`T=s(h)\\,\\delta`, linear in
:math:`\\delta` with a positive stiffness; after the solve the history takes the new openings and the solve is
repeated until no opening passes the history by more than ``update_tolerance`` x :math:`\\delta_c` (a staggered
fixed point, through :class:`liverfx.solve.stepper.Stepper`'s update loop). A monolithic Newton on the softening
law fails where the crack runs unstably (the 4 mm needle's first rupture, every cut-back); the fixed point walks
through the run at fixed tool position and ends in an equilibrium of the softening law with the damage
irreversible. Only a converged step commits the history.

The law's numbers are written once for numpy and UFL (:func:`secant_stiffness_N_mm3`, ``ops`` as in
:mod:`liverfx.geometry.tools`); its parameters are Constants, so a new toughness or opening needs no new forms.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import dolfinx.fem
import numpy as np
import ufl
from mpi4py import MPI

from liverfx import _compat
from liverfx.forms import compile_form
from liverfx.fracture import J_M2_TO_N_MM, STATION_DECIMALS
from liverfx.geometry.tools import NUMPY_OPS, UFL_OPS

#: the default share of the critical opening at which the traction peaks (delta_0 / delta_c): the initial
#: stiffness is then 2 G / (delta_0 delta_c). Measured on the main demo (refine 0.5 mm): 0.05 against 0.1 moves
#: the force at 16 and 20 mm by -0.1 and +0.0 %.
ELASTIC_OPENING_FRACTION = 0.1
#: the default length over which the tool's contact pressure is C1-smoothed on a cohesive path, in units of the
#: penetration at which the penalty presses with the cohesive strength (delta_0 / the contact stiffness ratio), so
#: that a stiffer contact is tighter in its penetration and in its smoothing alike. Withdrawn, an elastic tissue closes onto the receding cone with
#: every cut face node just touching it, and on the plain penalty's kink there Newton's line search stalls (the
#: retraction of tests/test_cohesive.py: 19937 Newton iterations at 0, 1226 at 0.8, 1059 at 2, 1044 at 4; the main
#: demo 1070, 1152, 1088 and 1073, its forces within 0.3 % of the plain penalty's at 2, the final one +0.4 % at 4)
CONTACT_SMOOTHING_RATIO = 2.0
#: the staggered update stops when no softening point's history lies further than this share of delta_c from
#: max(committed history, opening) (its fixed point; ``CohesiveWall._history_change_mm``)
UPDATE_TOLERANCE = 1e-4
#: The updates converge linearly: the largest change shrinks by a ratio rho (0.85-0.88 while the demo's needle
#: cuts: 30 plain updates a step). An update therefore moves each history by 1 + share x rho / (1 - rho) times
#: its change, rho from the attempt's last two updates: at share 1, Aitken's extrapolation to the limit. A
#: history extrapolated past its opening comes back in the next update (never below the committed one), and a
#: point reaches delta_c by its own opening only. Measured on the main demo (the plain penalty) against plain
#: updates to 1e-5 of delta_c (peak 1.8602 N, mean force after puncture 1.2737 N, 1956 Newton iterations): within
#: 0.03 % of both in 1070 iterations; plain updates to 1e-3 were 0.3 % above them in 1274. Without the way back,
#: share 0.5 damaged the slit of tests/test_cohesive.py 2 % too much at one row, and share 0.8 the demo's peak 0.8 %.
UPDATE_EXTRAPOLATION_SHARE = 1.0
#: the most an update multiplies the change by (rho near 1: the fixed point hardly contracts)
MAX_UPDATE_EXTRAPOLATION = 10.0
#: most history updates of one solve: a crack's unstable run at fixed tool position takes about a hundred (the
#: main demo's rupture step: 65 extrapolated updates, 161 plain ones)
MAX_UPDATES = 400
#: one update moves a softening point's history by at most this share of delta_c: a run then proceeds in small
#: jumps, each solve starting near its solution. A solve that fails after an update is solved again after one a
#: quarter as long, down to MIN_UPDATE_STEP_FRACTION; each converged solve doubles it back towards this.
UPDATE_STEP_FRACTION = 0.1
MIN_UPDATE_STEP_FRACTION = 1e-4


@dataclass(frozen=True)
class BilinearCohesiveLaw:
    """The traction-separation law of the path's face: ``fracture_energy_N_mm`` dissipated per mm^2 of face
    opened to ``critical_opening_mm``; the traction peaks at ``elastic_opening_fraction`` of it."""

    fracture_energy_N_mm: float
    critical_opening_mm: float
    elastic_opening_fraction: float = ELASTIC_OPENING_FRACTION

    def __post_init__(self):
        for name in ("fracture_energy_N_mm", "critical_opening_mm"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"cohesive law: {name} must be a positive number, got {value!r}")
        f = self.elastic_opening_fraction
        if not (isinstance(f, (int, float)) and 0.0 < f < 1.0):
            raise ValueError(f"cohesive law: elastic_opening_fraction must lie in (0, 1), got {f!r}")

    @property
    def peak_traction_MPa(self) -> float:
        return 2.0 * self.fracture_energy_N_mm / self.critical_opening_mm

    @property
    def elastic_opening_mm(self) -> float:
        return self.elastic_opening_fraction * self.critical_opening_mm

    @property
    def initial_stiffness_N_mm3(self) -> float:
        return self.peak_traction_MPa / self.elastic_opening_mm


def secant_stiffness_N_mm3(max_opening, peak_MPa, elastic_mm, critical_mm, ops=NUMPY_OPS):
    """The secant s(h) = envelope(h) / h at the largest opening ``max_opening`` = h so far: the initial stiffness
    up to delta_0, then the softening branch's, zero from delta_c on."""
    h = ops.max(max_opening, elastic_mm)  # the softening branch is only evaluated where h >= delta_0
    envelope = ops.where(ops.lt(h, critical_mm), peak_MPa * (critical_mm - h) / (critical_mm - elastic_mm), 0.0)
    return ops.where(ops.le(max_opening, elastic_mm), peak_MPa / elastic_mm, envelope / h)


def traction_MPa(opening, max_opening, peak_MPa, elastic_mm, critical_mm, ops=NUMPY_OPS):
    """Normal traction resisting ``opening`` (mm) with the history ``max_opening`` >= opening: the secant's on
    opening, the initial stiffness's on closing."""
    opening_stiffness = secant_stiffness_N_mm3(max_opening, peak_MPa, elastic_mm, critical_mm, ops)
    return ops.where(ops.gt(opening, 0.0), opening_stiffness * opening, peak_MPa / elastic_mm * opening)


def stored_energy_N_mm(opening, max_opening, peak_MPa, elastic_mm, critical_mm, ops=NUMPY_OPS):
    """Elastic energy per mm^2 of face at ``opening`` with the history ``max_opening``: the secant spring's on
    opening, the initial stiffness's on closing. With :func:`dissipated_energy_N_mm` it is the work the traction
    has done along any path of the law."""
    opening_stiffness = secant_stiffness_N_mm3(max_opening, peak_MPa, elastic_mm, critical_mm, ops)
    return ops.where(ops.gt(opening, 0.0), 0.5 * opening_stiffness * opening * opening,
                     0.5 * peak_MPa / elastic_mm * opening * opening)


def dissipated_energy_N_mm(max_opening, peak_MPa, elastic_mm, critical_mm, ops=NUMPY_OPS):
    """Energy dissipated per mm^2 of face by the history ``max_opening``: the area under the envelope up to it
    minus what the secant would give back, sigma_c (h - delta_0) / 2 on the softening branch, sigma_c delta_c / 2
    once opened."""
    h = ops.min(ops.max(max_opening, elastic_mm), critical_mm)
    return 0.5 * peak_MPa * (h - elastic_mm) / (critical_mm - elastic_mm) * critical_mm


@dataclass(frozen=True)
class CohesiveSpec:
    """What the insertion needs to hold its crack path by a cohesive law: the facet ``group`` and the held
    component (its normal), the toughness and Gokgol's crack area per mm (whole body), the critical opening, how
    stiff the contact is made relative to the law's initial stiffness, and how long the ramp its pressure is
    smoothed over is, in units of the penetration at which the contact presses with the law's strength."""

    group: str
    toughness_J_m2: float
    area_per_length_mm: float
    critical_opening_mm: float
    elastic_opening_fraction: float = ELASTIC_OPENING_FRACTION
    contact_stiffness_ratio: float = 10.0
    contact_smoothing_ratio: float = CONTACT_SMOOTHING_RATIO
    precut_mm: float = 0.0
    component: int = 0


class CohesiveWall:
    """The cohesive law on facet group ``group`` of ``problem``: an interface term of its internal virtual work
    (so the ledger books its work as internal work: stored plus dissipated), the history, and the crack's
    measures. An internal-variable holder for the Stepper (commit, reset) and one of its update loop's members
    (augmentation_needed, augment, multiplier_values, restore_multiplier)."""

    #: the updates are a fixed point: a solve between two of them may stop short (the Stepper's update loop)
    accepts_inexact_solves = True

    def __init__(self, problem, group: str, *, toughness_J_m2: float, area_per_length_mm: float,
                 critical_opening_mm: float, elastic_opening_fraction: float = ELASTIC_OPENING_FRACTION,
                 symmetry_factor: float = 1.0, component: int = 0, precut_mm: float = 0.0,
                 update_tolerance: float | None = None):
        self.problem, self.group, self.component = problem, group, component
        self.symmetry_factor = float(symmetry_factor)
        self.update_tolerance = float(UPDATE_TOLERANCE if update_tolerance is None else update_tolerance)
        mesh = problem.mesh
        tag = problem.tagged.facet_tag(group)
        self.ds = problem.ds(tag)
        weight = problem.kinematics.weight

        def measure(form):
            return mesh.comm.allreduce(dolfinx.fem.assemble_scalar(compile_form(form, label="cohesive_measure")),
                                       op=MPI.SUM)

        one = dolfinx.fem.Constant(mesh, _compat.ScalarType(1.0))
        length_mm = measure(one * self.ds)
        if not length_mm > 0.0:
            raise ValueError(f"cohesive wall: facet group {group!r} is empty")
        #: the modelled face's reference area per mm of path (2 pi r0 on the channel wall, the thickness)
        self.face_area_per_length_mm = measure(weight * self.ds) / length_mm
        self.J_to_face = J_M2_TO_N_MM * float(area_per_length_mm) / (self.symmetry_factor *
                                                                    self.face_area_per_length_mm)
        self.area_per_length_mm = float(area_per_length_mm)
        self._constants = {name: dolfinx.fem.Constant(mesh, _compat.ScalarType(1.0))
                           for name in ("peak_MPa", "elastic_mm", "critical_mm")}
        self.set_parameters(toughness_J_m2, critical_opening_mm, elastic_opening_fraction)

        sub = problem.displacement_space.sub(component)
        collapsed, parent_of_collapsed = sub.collapse()
        self._parent = np.asarray(parent_of_collapsed)
        fdim = mesh.topology.dim - 1
        self._path_dofs = np.asarray(dolfinx.fem.locate_dofs_topological(collapsed, fdim, problem.tagged.facets(group)))
        path_xy_mm = collapsed.tabulate_dof_coordinates()[self._path_dofs, :2]
        self._path_x_mm, self._path_y_mm = path_xy_mm[:, 0], path_xy_mm[:, 1]
        vertex_space = _compat.function_space(mesh, "Lagrange", 1)
        vertex_y = vertex_space.tabulate_dof_coordinates()[
            dolfinx.fem.locate_dofs_topological(vertex_space, fdim, problem.tagged.facets(group)), 1]
        all_vertex_y = np.concatenate(mesh.comm.allgather(np.round(vertex_y, STATION_DECIMALS)))
        #: the path dofs at mesh vertices (the stations of liverfx.fracture.CrackPath), owned ones only
        owned = self._path_dofs < collapsed.dofmap.index_map.size_local * collapsed.dofmap.index_map_bs
        self._station_dofs = owned & np.isin(np.round(self._path_y_mm, STATION_DECIMALS), all_vertex_y)
        self._top_y_mm = mesh.comm.allreduce(float(np.max(self._path_y_mm)) if self._path_y_mm.size else -math.inf,
                                             op=MPI.MAX)
        #: the largest normal opening of each path dof so far (mm): the damage, committed after convergence
        self.max_opening = dolfinx.fem.Function(collapsed, name="max_opening")
        #: 1 where the face is fully opened (the crack), 0 elsewhere: shaft friction acts there only
        self.opened_indicator = dolfinx.fem.Function(collapsed, name="opened")
        self.precut_mm = precut_mm
        self._committed = None
        self._step_fraction = UPDATE_STEP_FRACTION
        self._last_change_mm = None  # the largest change at the attempt's last update (extrapolation)

        u = ufl.split(problem.unknown)[0] if problem.displacement_space is not problem.space else problem.unknown
        c = self._constants
        opening = u[component]
        numbers = (c["peak_MPa"], c["elastic_mm"], c["critical_mm"])
        self.traction = traction_MPa(opening, self.max_opening, *numbers, ops=UFL_OPS)
        problem.add_interface_term(self.traction * problem.test_displacement[component] * weight * self.ds)
        h = ufl.max_value(self.max_opening, 0.0)
        self._dissipated_form = compile_form(dissipated_energy_N_mm(h, *numbers, ops=UFL_OPS) * weight * self.ds,
                                             label="cohesive_dissipated")
        self._stored_form = compile_form(stored_energy_N_mm(opening, h, *numbers, ops=UFL_OPS) * weight * self.ds,
                                         label="cohesive_stored")
        self._opened_form = compile_form(ufl.conditional(ufl.ge(h, c["critical_mm"]), 1.0, 0.0) * self.ds,
                                         label="cohesive_opened")
        self._zone_form = compile_form(ufl.conditional(ufl.And(ufl.gt(h, c["elastic_mm"]),
                                                               ufl.lt(h, c["critical_mm"])), 1.0, 0.0) * self.ds,
                                       label="cohesive_zone")
        self.reset()

    # -- parameters ------------------------------------------------------------------------------------------
    def set_parameters(self, toughness_J_m2: float, critical_opening_mm: float,
                       elastic_opening_fraction: float = ELASTIC_OPENING_FRACTION) -> None:
        """The law for toughness ``toughness_J_m2`` (J/m^2 of Gokgol's crack area) and opening (no new forms)."""
        if not (isinstance(toughness_J_m2, (int, float)) and math.isfinite(toughness_J_m2) and toughness_J_m2 > 0):
            raise ValueError(f"cohesive wall: toughness_J_m2 must be positive, got {toughness_J_m2!r}")
        self.toughness_J_m2 = float(toughness_J_m2)
        self.law = BilinearCohesiveLaw(self.toughness_J_m2 * self.J_to_face, float(critical_opening_mm),
                                       float(elastic_opening_fraction))
        self._constants["peak_MPa"].value = self.law.peak_traction_MPa
        self._constants["elastic_mm"].value = self.law.elastic_opening_mm
        self._constants["critical_mm"].value = self.law.critical_opening_mm

    # -- the history -----------------------------------------------------------------------------------------
    def _openings_mm(self) -> np.ndarray:
        return self.problem.unknown.x.array[self._parent[self._path_dofs]]

    def _set_history(self, values: np.ndarray) -> None:
        self.max_opening.x.array[self._path_dofs] = values
        opened = self.opened_indicator.x.array
        opened[:] = 0.0
        opened[self._path_dofs[values >= self.law.critical_opening_mm]] = 1.0

    def reset(self) -> None:
        """Undamaged, except the ``precut_mm`` next to the surface, opened from the start."""
        self.max_opening.x.array[:] = 0.0
        precut = self._path_y_mm > self._top_y_mm - self.precut_mm - 1e-9 if self.precut_mm > 0 else \
            np.zeros(len(self._path_dofs), dtype=bool)
        self._set_history(np.where(precut, self.law.critical_opening_mm, 0.0))
        self._committed = self.max_opening.x.array.copy()
        self._last_change_mm = None

    def commit(self, t_s: float | None = None) -> None:
        self._step_fraction = math.inf  # the converged openings, taken whole
        self.augment()
        self._step_fraction = UPDATE_STEP_FRACTION
        self._committed = self.max_opening.x.array.copy()

    def rollback(self) -> None:
        self._step_fraction = UPDATE_STEP_FRACTION
        self._last_change_mm = None
        self.max_opening.x.array[:] = self._committed
        self._set_history(self._committed[self._path_dofs])

    # the Stepper's update loop: the staggered damage update
    def _history_change_mm(self) -> tuple[np.ndarray, np.ndarray, float]:
        """The path dofs' openings; the change each softening point's history needs to reach the fixed point of
        this attempt, max(committed history, opening), both floored at delta_0 (negative where an extrapolated
        update went past the opening: within an attempt the history comes back, never below the committed one;
        zero on the fully opened face, which carries no traction); and the largest size of a change over the
        whole body."""
        openings = self._openings_mm()
        h = self.max_opening.x.array[self._path_dofs]
        law = self.law
        change = np.maximum(np.maximum(self._committed[self._path_dofs], openings), law.elastic_opening_mm) \
            - np.maximum(h, law.elastic_opening_mm)
        change[h >= law.critical_opening_mm] = 0.0
        worst = self.problem.mesh.comm.allreduce(float(np.abs(change).max()) if change.size else 0.0, op=MPI.MAX)
        return openings, change, worst

    def augmentation_needed(self) -> str | None:
        *_, worst = self._history_change_mm()
        if worst > self.update_tolerance * self.law.critical_opening_mm:
            return f"the cohesive face's history is {worst:.3g} mm from its opening"
        return None

    def update_extrapolation(self, worst_mm: float) -> float:
        """What the next update multiplies the history's changes by, from the largest change now and at the
        attempt's last update (:data:`UPDATE_EXTRAPOLATION_SHARE`)."""
        previous = self._last_change_mm
        if previous is None or not 0.0 < worst_mm < previous:
            return 1.0
        rho = worst_mm / previous
        return min(1.0 + UPDATE_EXTRAPOLATION_SHARE * rho / (1.0 - rho), MAX_UPDATE_EXTRAPOLATION)

    def augment(self) -> None:
        h = self.max_opening.x.array[self._path_dofs]
        law = self.law
        openings, change, worst = self._history_change_mm()
        if self._step_fraction == math.inf:  # the converged state: its openings taken whole, nothing comes back
            self._last_change_mm = None
            self._set_history(np.maximum(h, openings))
            return
        factor, self._last_change_mm = self.update_extrapolation(worst), worst
        floor = np.maximum(h, law.elastic_opening_mm)
        target = floor + factor * change
        # only a point's own opening opens it fully: an extrapolation to delta_c is the plain update
        target = np.where(target < law.critical_opening_mm, target, floor + change)
        target = np.where(change != 0.0, np.minimum(target, floor + self._step_fraction * law.critical_opening_mm),
                          np.maximum(h, openings))
        self._set_history(np.maximum(target, self._committed[self._path_dofs]))

    def shorten_update(self) -> bool:
        """The next update a quarter as long (after a solve that failed); False when it is as short as allowed."""
        if self._step_fraction <= MIN_UPDATE_STEP_FRACTION:
            return False
        self._step_fraction = max(0.25 * self._step_fraction, MIN_UPDATE_STEP_FRACTION)
        return True

    def update_converged(self) -> None:
        self._step_fraction = min(2.0 * self._step_fraction, UPDATE_STEP_FRACTION)

    def multiplier_values(self) -> np.ndarray:
        return self.max_opening.x.array.copy()

    def restore_multiplier(self, values: np.ndarray) -> None:
        self._last_change_mm = None
        self._set_history(values[self._path_dofs])

    def history_restored(self) -> None:
        """After :attr:`max_opening` was loaded from a checkpoint: take it as the committed history."""
        self._set_history(self.max_opening.x.array[self._path_dofs].copy())
        self._committed = self.max_opening.x.array.copy()

    # -- measures (whole body) -------------------------------------------------------------------------------
    def _total(self, form) -> float:
        return self.problem.mesh.comm.allreduce(dolfinx.fem.assemble_scalar(form), op=MPI.SUM)

    def dissipated_Nmm(self) -> float:
        """Energy the face's damage has dissipated, whole body (N mm)."""
        return self.symmetry_factor * self._total(self._dissipated_form)

    def stored_energy_Nmm(self) -> float:
        """Elastic energy the face holds at the current opening and history, whole body (N mm)."""
        return self.symmetry_factor * self._total(self._stored_form)

    def opened_length_mm(self) -> float:
        """Reference length of path opened to the critical opening (the crack), precut included."""
        return self._total(self._opened_form)

    def opened_stations(self) -> int:
        """Path vertices opened to the critical opening beyond the precut (CrackPath's released nodes)."""
        h = self.max_opening.x.array[self._path_dofs]
        beyond = self._path_y_mm <= self._top_y_mm - self.precut_mm + 1e-9 if self.precut_mm > 0 else True
        local = int(np.count_nonzero(self._station_dofs & (h >= self.law.critical_opening_mm) & beyond))
        return self.problem.mesh.comm.allreduce(local, op=MPI.SUM)

    def opened_points_mm(self) -> np.ndarray:
        """Reference positions (x, y) of the path's vertices opened to the critical opening, precut included,
        from the mouth inwards (largest y first), the same on every rank: the crack to draw."""
        opened = self._station_dofs & (self.max_opening.x.array[self._path_dofs] >= self.law.critical_opening_mm)
        local = np.column_stack([self._path_x_mm[opened], self._path_y_mm[opened]])
        points = np.concatenate(self.problem.mesh.comm.allgather(local)).reshape(-1, 2)
        points = np.round(points, STATION_DECIMALS) + 0.0  # + 0.0: no -0.0
        return points[np.argsort(-points[:, 1], kind="stable")]

    def process_zone_mm(self) -> float:
        """Reference length of path softening: past the peak, not yet opened."""
        return self._total(self._zone_form)

    @property
    def start_length_mm(self) -> float:
        """The crack's length at the start: its precut."""
        return float(self.precut_mm)

    def crack_area_mm2(self) -> float:
        """Gokgol's crack area of the opened length: the area per mm x the length."""
        return self.area_per_length_mm * self.opened_length_mm()
