"""Rigid tool against the tissue boundary: penalty normal contact and regularised Coulomb friction, in UFL.

The tool is a rigid analytic shape (:mod:`liverfx.geometry.tools`) given by its signed distance g(x) and outward
unit normal n(x), evaluated at the *current* position x = X + u of every boundary point of the candidate facet
groups (the free surface and the crack faces), relative to the tool's current placement (``offset_mm``, a
2-vector fem.Constant the driver moves in time). With <a> = max(a, 0):

- normal pressure   p = kappa <-g>               (penalty, N/mm^3 times mm = MPa)
  or, augmented,    p = kappa <lambda/kappa - g> (augmented Lagrangian: Uzawa updates of the nodal multiplier
                                                  lambda between Newton solves, :meth:`RigidToolContact.augment`)
- friction traction t_T = -mu p s / sqrt(s^2 + eps^2) tau,  s = ((u - u_n) - (o - o_n)) . tau

where tau is the tool's tangent, (u_n, o_n) the last committed state and eps the slip regularisation (mm): a
slip much larger than eps gives mu p (Coulomb), a slip much smaller sticks elastically. The traction on the body
is p n + t_T; its virtual work enters the residual. Everything is integrated on the reference boundary with the
mode's weight (2 pi R or the thickness), so the force and energies are totals in N and N mm.

With the multiplier the penetration left after the updates is what the tolerance states, whatever the penalty:
lambda converges to the contact pressure, kappa only sets how fast (each update cuts the penetration by about
kappa / (kappa + the local tissue stiffness)). The multiplier is a nodal field of the displacement's element on
the contact groups' nodes, updated there from the nodal gap, and the augmented contact is integrated at those
nodes (:func:`nodal_facet_quadrature`), so the conditions the updates hold are the ones the integral sees.

Okamura's modified Karnopp law (eq. 4) is a *shaft* friction per unit contact length: :class:`KarnoppShaftFriction`,
a force on the tool (not a traction in the form) times :meth:`RigidToolContact.contact_length_mm`, which the
scenario runner adds to the needle's force (``[tool.shaft_friction]``).
"""

from __future__ import annotations

from dataclasses import dataclass

import dolfinx.fem
import dolfinx.fem.petsc
import numpy as np
import ufl
from mpi4py import MPI
from petsc4py import PETSc

from liverfx import _compat
from liverfx.forms import compile_form
from liverfx.geometry.tools import NUMPY_OPS, UFL_OPS


def nodal_facet_quadrature(degree: int) -> dict:
    """Measure metadata of a facet rule whose points are the facet's nodes of a Lagrange element of ``degree``
    (Gauss-Lobatto: the vertices for 1, the vertices and the midpoint, Simpson's rule, for 2). The augmented
    contact is integrated there, so its pressure is the nodal multiplier plus the penalty on the nodal gap and the
    contact conditions Uzawa holds at the nodes hold wherever the integral looks. With Gauss points between the
    nodes, the multiplier interpolated from a loaded node pressed where the gap was open (measured on the default
    demo: the contact tractions did net work on the tissue, a quarter of the tool's work)."""
    if degree not in (1, 2):
        raise ValueError(f"contact: the augmented Lagrangian needs displacement degree 1 or 2 (Lagrange nodes that "
                         f"are Gauss-Lobatto points), got {degree}")
    return {"quadrature_degree": 2 * degree - 1, "quadrature_rule": "GLL"}


class ContactFormChanged(ValueError):
    """A change the prepared contact forms cannot take: the model must be built again."""


class ToolFormChanged(ContactFormChanged):
    """A tool whose distance has another form than the one the contact forms were built with."""


@dataclass(frozen=True)
class HeldLine:
    """Tissue held on a straight crack path ahead of its front: the reference points x = ``x_mm``, y <=
    ``front_y_mm`` (a fem.Constant the crack moves as it advances). The path is the tool's axis (the symmetry line,
    or the channel wall the channel needle is centred on), and held tissue can move only along it: the tip cannot
    push it aside, only ahead of itself. So there the gap is the point's height above the tip's lowest point,
    counted as penetration, with the normal (0, -1) along the path. Through the tool's own distance a held point
    above a sharp apex is pushed sideways, into its constraint, and only the penalty keeps the tip from passing
    through it; and the normal turns from straight down to the flank's across the apex, where a held point sits,
    so that a multiplier's pressure at zero gap makes the residual jump there."""

    x_mm: float
    front_y_mm: object  # dolfinx.fem.Constant
    #: how close to the front a reference point's height must be to count as at it (mm): the crack path's
    #: (:data:`liverfx.fracture.STATION_TOLERANCE_MM`), so that the contact holds what the crack holds
    front_tolerance_mm: float

    #: how close to the path's line a reference point counts as on it (mm): the crack finds its line by facet
    #: tags, the contact by position, so this leaves room for vertices a geometry operation left a little off it;
    #: the nearest other node is micrometres away at the least
    ON_LINE_MM = 1e-7

    def ufl_condition(self, X):
        return ufl.And(ufl.lt(abs(X[0] - self.x_mm), self.ON_LINE_MM),
                       ufl.le(X[1], self.front_y_mm + self.front_tolerance_mm))

    def holds(self, X: np.ndarray) -> np.ndarray:
        front = float(self.front_y_mm.value)
        return (np.abs(X[:, 0] - self.x_mm) < self.ON_LINE_MM) & (X[:, 1] <= front + self.front_tolerance_mm)


def _positive_part(a):
    return ufl.conditional(ufl.gt(a, 0.0), a, 0.0)


def _ramp(a, delta, ops):
    """Pressure per unit penalty (mm) at the effective penetration ``a``: <a>, or, with a smoothing length
    ``delta``, rising quadratically over the first delta (C1 at first touch)."""
    if delta is None:
        return ops["positive"](a)
    a = ops["positive"](a)
    return ops["where"](ops["lt"](a, delta), a ** 2 / (2 * delta), a - delta / 2)


def _ramp_integral(a, delta, ops):
    """The integral of :func:`_ramp` from 0 to ``a`` (mm^2): the contact's stored energy per unit penalty."""
    if delta is None:
        return ops["positive"](a) ** 2 / 2
    a = ops["positive"](a)
    return ops["where"](ops["lt"](a, delta), a ** 3 / (6 * delta), a ** 2 / 2 - delta * a / 2 + delta ** 2 / 6)


_UFL_RAMP_OPS = {"positive": _positive_part, "where": ufl.conditional, "lt": ufl.lt}
_NUMPY_RAMP_OPS = {"positive": lambda a: np.maximum(a, 0.0), "where": np.where, "lt": np.less}


class RigidToolContact:
    """Penalty contact with regularised Coulomb friction between ``tool`` and facet ``groups`` of ``problem``.

    ``penalty_N_mm3`` is kappa; ``friction_coefficient`` mu (0: frictionless); ``slip_regularisation_mm`` eps.
    Pass it to the Stepper's ``states``: slip is measured from the last committed state, and that reference
    moves on only when the next step is prepared, so outputs evaluated after a step still see its friction.

    ``held_line`` (:class:`HeldLine`): tissue held on a crack path is pushed along it, not through the tool's
    distance.

    ``augmented``: the pressure carries the nodal multiplier :attr:`multiplier` (MPa), and the contact is also one
    of the Stepper's ``augmented`` constraints: after a converged solve :meth:`augmentation_needed` says whether
    the contact conditions hold to ``penetration_tolerance_mm``, :meth:`augment` updates the multiplier for the
    next solve. The multiplier is committed and rolled back with the step, like the slip reference.
    """

    def __init__(self, problem, tool, groups, *, penalty_N_mm3: float, friction_coefficient: float = 0.0,
                 slip_regularisation_mm: float = 1e-3, tip_y_mm: float = 0.0, initial_offset_mm=(0.0, 0.0),
                 friction_groups=None, friction_mask=None, penalty_smoothing_mm: float = 0.0,
                 augmented: bool = False, penetration_tolerance_mm: float = 0.01,
                 held_line: HeldLine | None = None):
        for key, value, lower in (("penalty_N_mm3", penalty_N_mm3, 0.0),
                                  ("slip_regularisation_mm", slip_regularisation_mm, 0.0)):
            if not (np.isfinite(value) and value > lower):
                raise ValueError(f"contact: {key} must be positive, got {float(value)}")
        if not (np.isfinite(friction_coefficient) and friction_coefficient >= 0.0):
            raise ValueError(f"contact: friction_coefficient must be >= 0, got {float(friction_coefficient)}")
        self.problem, self.tool, self.groups = problem, tool, list(groups)
        self.tip_y_mm = float(tip_y_mm)
        mesh = problem.mesh
        self.penalty = dolfinx.fem.Constant(mesh, _compat.ScalarType(penalty_N_mm3))
        self.friction_coefficient = dolfinx.fem.Constant(mesh, _compat.ScalarType(friction_coefficient))
        self.slip_regularisation_mm = dolfinx.fem.Constant(mesh, _compat.ScalarType(slip_regularisation_mm))
        start = np.asarray(initial_offset_mm, dtype=_compat.ScalarType)
        self._initial_offset_mm = start.copy()
        self.offset_mm = dolfinx.fem.Constant(mesh, start.copy())
        self.offset_previous_mm = dolfinx.fem.Constant(mesh, start.copy())
        self.previous_state = dolfinx.fem.Function(problem.space, name="committed_state")

        u, v = problem.displacement_ufl, problem.test_displacement
        u_previous = self.previous_state if u is problem.unknown else ufl.split(self.previous_state)[0]
        X = ufl.SpatialCoordinate(mesh)
        relative = X + u - self.offset_mm
        # the tool's size and angle as Constants: a new needle of the same kind compiles nothing (update_tool)
        self.shape = {name: dolfinx.fem.Constant(mesh, _compat.ScalarType(value))
                      for name, value in tool.shape_numbers().items()}
        gap, nx, ny = tool.signed_distance(relative[0], relative[1], self.tip_y_mm, UFL_OPS, self.shape)
        self.held_line = held_line
        if held_line is not None:
            held = held_line.ufl_condition(X)
            gap = ufl.conditional(held, self.tip_y_mm - relative[1], gap)
            nx, ny = ufl.conditional(held, 0.0, nx), ufl.conditional(held, -1.0, ny)
        normal = ufl.as_vector([nx, ny])
        tangent = ufl.as_vector([-ny, nx])
        self.gap = gap
        # With a smoothing length delta > 0 the pressure rises quadratically over the first delta of penetration
        # (C1 in the gap): the kink of the plain penalty at first touch otherwise stalls Newton's line search
        # where many facets touch and leave a sharp tip at once.
        delta = float(penalty_smoothing_mm)
        if delta < 0 or not np.isfinite(delta):
            raise ValueError(f"contact: penalty_smoothing_mm must be >= 0, got {delta}")
        tolerance = float(penetration_tolerance_mm)
        if not (np.isfinite(tolerance) and tolerance > 0.0):
            raise ValueError(f"contact: penetration_tolerance_mm must be positive, got {tolerance}")
        self.penetration_tolerance_mm = tolerance
        if augmented and delta / 2 > tolerance:
            raise ValueError(f"contact: penalty_smoothing_mm {delta:g} must be at most twice "
                             f"penetration_tolerance_mm {tolerance:g} with a multiplier (it presses across a gap of "
                             "up to half its length)")
        # whether the penalty is smoothed shapes the form; the length itself is a Constant
        self.penalty_smoothing_mm = dolfinx.fem.Constant(mesh, _compat.ScalarType(delta)) if delta > 0 else None
        self.augmented = bool(augmented)
        self._setup_sampler()
        if self.augmented:
            self._setup_multiplier()
            # The multiplier shifts the penetration (mm). A smoothed ramp is shifted by half its length as well:
            # its pressure is then kappa (lambda / kappa - g) once loaded, so Uzawa's fixed point has g = 0, and
            # it presses across a gap of at most delta / 2 (which the scenario keeps within the tolerance).
            effective = self.multiplier / self.penalty - gap
            if self.penalty_smoothing_mm is not None:
                effective = effective + self.penalty_smoothing_mm / 2
            energy_density = None
        else:
            self.multiplier = None
            effective = -gap
            energy_density = self.penalty * _ramp_integral(effective, self.penalty_smoothing_mm, _UFL_RAMP_OPS)
        self.pressure = self.penalty * _ramp(effective, self.penalty_smoothing_mm, _UFL_RAMP_OPS)
        slip = ufl.dot((u - u_previous) - (self.offset_mm - self.offset_previous_mm), tangent)
        eps = self.slip_regularisation_mm
        # ``friction_mask`` (a scalar Function, 0..1) switches friction off where it is 0: on a crack path, the
        # part still held is intact tissue ahead of the tip, not a face sliding along the shaft.
        mask = friction_mask if friction_mask is not None else 1.0
        self.friction_mask = friction_mask
        self.friction_traction = -mask * self.friction_coefficient * self.pressure * slip / \
            ufl.sqrt(slip * slip + eps * eps) * tangent
        self.traction = self.pressure * normal + self.friction_traction
        self.slip = slip

        weight = problem.kinematics.weight

        if self.augmented:
            ds = ufl.Measure("ds", domain=mesh, subdomain_data=problem.tagged.facet_tags,
                             metadata=nodal_facet_quadrature(problem.degree))
        else:
            ds = problem.ds

        def measure(groups):
            tags = []
            for group in groups:
                tag = problem.tagged.facet_tag(group)
                tags.extend(tag if isinstance(tag, tuple) else [tag])
            return ds(tuple(tags)) if len(tags) > 1 else ds(tags[0])

        # Friction may act on a subset only (e.g. the crack faces along the shaft, not the free surface).
        self.friction_groups = list(friction_groups) if friction_groups is not None else list(self.groups)
        unknown_groups = sorted(set(self.friction_groups) - set(self.groups))
        if unknown_groups:
            raise ValueError(f"contact: friction_groups {unknown_groups} are not contact groups {self.groups}")
        self.ds = measure(self.groups)
        self.ds_friction = measure(self.friction_groups) if self.friction_groups else None
        normal_traction = self.pressure * normal
        self._normal_term = -ufl.dot(normal_traction, v) * weight * self.ds
        self._normal_vector_form = self._normal_vector = None  # compiled when first asked for
        terms = self._normal_term
        if self.ds_friction is not None:
            terms = terms - ufl.dot(self.friction_traction, v) * weight * self.ds_friction
        problem.add_residual_term(terms)

        def force_component(i):
            form = normal_traction[i] * weight * self.ds
            if self.ds_friction is not None:
                form = form + self.friction_traction[i] * weight * self.ds_friction
            return compile_form(form, label="contact_force")

        self._force_forms = [force_component(i) for i in range(2)]
        self._energy_form = None if energy_density is None else compile_form(energy_density * weight * self.ds,
                                                                             label="contact_energy")
        if self.augmented:
            test = ufl.TestFunction(self.multiplier.function_space)
            weights = dolfinx.fem.petsc.assemble_vector(compile_form(test * weight * self.ds,
                                                                     label="contact_nodal_weights"))
            weights.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
            local = weights.getLocalSize()
            self._multiplier_owned = self._contact_nodes < local
            full = np.zeros(len(self.multiplier.x.array))
            full[:local] = weights.array
            self._multiplier_weights = full[self._contact_nodes]
            weights.destroy()
        self._normal_form = compile_form(self.pressure * weight * self.ds, label="contact_normal")
        # The push along the path on the tissue still held there (its normal is (0, -1)): what a cutting tip has
        # to reach to cut the front (ContactInsertion with CrackSpec.tip_cuts).
        self._held_push_form = None if held_line is None else compile_form(
            ufl.conditional(held_line.ufl_condition(X), self.pressure, 0.0) * weight * self.ds,
            label="contact_held_push")
        # Friction tractions as an assembled nodal vector and as a resultant: the ledger integrates the friction
        # dissipation with the same trapezoidal rule as every other work term.
        if self.ds_friction is not None:
            self.friction_vector_form = compile_form(ufl.dot(self.friction_traction, v) * weight *
                                                     self.ds_friction, label="friction_vector")
            self.friction_resultant_forms = [compile_form(self.friction_traction[i] * weight * self.ds_friction,
                                                          label="friction_resultant") for i in range(2)]
        else:
            self.friction_vector_form, self.friction_resultant_forms = None, []
        # Reference length of the friction faces the tool presses on (released ones only, with a mask): the
        # length Okamura's shaft friction per mm applies to.
        self._contact_length_form = None if self.ds_friction is None else compile_form(
            mask * ufl.conditional(ufl.gt(self.pressure, 0.0), 1.0, 0.0) * self.ds_friction, label="contact_length")

    def update_tool(self, tool) -> None:
        """Take ``tool``'s size and angle into the forms. It must have the shape the forms were built for (the
        same kind, a rounded tip if and only if the old one had one): otherwise a ValueError, and the model must
        be built again."""
        numbers = tool.shape_numbers()
        same_form = (type(tool) is type(self.tool) and set(numbers) == set(self.shape)
                     and getattr(tool, "rounded_tip", False) == getattr(self.tool, "rounded_tip", False))
        if not same_form:
            raise ToolFormChanged(f"contact: the forms were built for {self.tool!r}; {tool!r} needs new forms")
        for name, value in numbers.items():
            self.shape[name].value = value
        self.tool = tool

    def set_penalty_smoothing_mm(self, delta_mm: float) -> None:
        """A new smoothing length for the prepared forms: > 0 if and only if they were built with one (the ramp
        divides by its length); otherwise ContactFormChanged, and the model must be built again."""
        delta = float(delta_mm)
        if not (np.isfinite(delta) and delta >= 0.0):
            raise ValueError(f"contact: penalty_smoothing_mm must be >= 0, got {delta}")
        if (self.penalty_smoothing_mm is None) != (delta == 0.0):
            raise ContactFormChanged("the contact forms were built " +
                                     ("without" if self.penalty_smoothing_mm is None else "with") + " a smoothing")
        if self.penalty_smoothing_mm is not None:
            self.penalty_smoothing_mm.value = delta

    @property
    def tangent_is_symmetric(self) -> bool:
        """Friction's tangent is not symmetric; the normal penalty's is (the Hessian of its energy, as long as the
        tool's normal is the gradient of its signed distance: measured on the node-release demo, every Jacobian
        symmetric to 5e-16 of its norm). Inside a pre-cut channel the distance is the wall's and the normal the
        cone's, which is not: the solver checks each Jacobian it factorises as symmetric. A friction mask that is 0
        everywhere (no crack face released yet) leaves no friction in the form either. Collective."""
        if self.ds_friction is None or float(self.friction_coefficient.value) == 0.0:
            return True
        if self.friction_mask is None:
            return False
        values = self.friction_mask.x.array
        local = float(np.max(np.abs(values))) if values.size else 0.0
        return self.problem.mesh.comm.allreduce(local, op=MPI.MAX) == 0.0

    # -- state -----------------------------------------------------------------------------------------------
    def move_to(self, offset_mm) -> None:
        self.offset_mm.value[:] = np.asarray(offset_mm, dtype=float)

    def commit(self, t_s: float | None = None) -> None:
        self._committed = (self.problem.unknown.x.array.copy(), np.array(self.offset_mm.value, dtype=float))
        if self.augmented:
            self._multiplier_committed = self.multiplier_values()

    def prepare(self, t_next_s: float | None = None) -> None:
        committed = getattr(self, "_committed", None)
        if committed is not None:
            self._reference_before = (self.previous_state.x.array.copy(),
                                      np.array(self.offset_previous_mm.value, dtype=float), committed)
            self.previous_state.x.array[:] = committed[0]
            self.offset_previous_mm.value[:] = committed[1]
            self._committed = None

    def reset(self) -> None:
        """The tool back at its start, no slip history (the caller zeroes the problem's unknown)."""
        self.offset_mm.value[:] = self._initial_offset_mm
        self.offset_previous_mm.value[:] = self._initial_offset_mm
        self.previous_state.x.array[:] = 0.0
        self._committed = None
        self._reference_before = None
        if self.augmented:
            self.multiplier.x.array[:] = 0.0
            self._multiplier_committed = self.multiplier_values()

    def checkpoint_state(self) -> dict:
        """The tool's position and the slip reference's (JSON); the reference field itself is
        :attr:`previous_state`, saved as a function of the checkpoint. Only between steps (after a commit)."""
        return {"offset_mm": np.asarray(self.offset_mm.value, dtype=float).tolist(),
                "offset_previous_mm": np.asarray(self.offset_previous_mm.value, dtype=float).tolist(),
                "committed": getattr(self, "_committed", None) is not None}

    def restore_checkpoint_state(self, state: dict) -> None:
        """After the problem's unknown and :attr:`previous_state` are restored: the tool where it was, and the
        committed state the next step starts its slip from."""
        self.offset_mm.value[:] = state["offset_mm"]
        self.offset_previous_mm.value[:] = state["offset_previous_mm"]
        self._committed = None
        self._reference_before = None
        if self.augmented:  # the multiplier field itself is restored with the checkpoint's functions
            self._multiplier_committed = self.multiplier_values()
        if state["committed"]:
            self.commit()

    def rollback(self) -> None:
        before = getattr(self, "_reference_before", None)
        if before is not None and self._committed is None:
            self.previous_state.x.array[:] = before[0]
            self.offset_previous_mm.value[:] = before[1]
            self._committed = before[2]
        self._reference_before = None
        if self.augmented:
            self.restore_multiplier(self._multiplier_committed)

    # -- augmented Lagrangian (the Stepper's ``augmented`` protocol) ----------------------------------------
    def _setup_multiplier(self) -> None:
        """The multiplier: a scalar field of the displacement's element (the sampler's node space), nonzero only
        at the contact nodes."""
        self.multiplier = dolfinx.fem.Function(self._node_space, name="contact_multiplier")
        self._multiplier_committed = self.multiplier_values()

    def _updated_multiplier(self) -> np.ndarray:
        """Uzawa's update at the contact nodes, lambda <- kappa ramp(lambda / kappa - g): the pressure the current
        solution carries there."""
        return self._nodal_pressure(self._node_gaps_mm())

    def _nodal_pressure(self, gap: np.ndarray) -> np.ndarray:
        """The augmented pressure (MPa) at the contact nodes for their gaps ``gap``, as the form has it."""
        kappa = float(self.penalty.value)
        delta = None if self.penalty_smoothing_mm is None else float(self.penalty_smoothing_mm.value)
        effective = self.multiplier.x.array[self._contact_nodes] / kappa - gap + (delta or 0.0) / 2
        return kappa * _ramp(effective, delta, _NUMPY_RAMP_OPS)

    def augmentation_needed(self) -> str | None:
        """None if the contact conditions hold to the tolerance at every contact node (over all ranks), else what
        is wrong. The measure is the update's change of lambda / kappa (mm): at a node in contact its penetration,
        at a node that has opened the smaller of its gap and the pressure it still carries over kappa. So both
        penetration and pressure across an open gap are held to ``penetration_tolerance_mm``."""
        gap = self._node_gaps_mm()
        change = np.abs(self._nodal_pressure(gap) - self.multiplier.x.array[self._contact_nodes])
        local = max(float(np.max(change)) / float(self.penalty.value), float(np.max(-gap))) if change.size else 0.0
        error = self.problem.mesh.comm.allreduce(local, op=MPI.MAX)
        if error > self.penetration_tolerance_mm:
            return (f"the contact conditions hold to {error:.3g} mm (penetration {self.max_penetration_mm():.3g} "
                    f"mm), not to the tolerance {self.penetration_tolerance_mm:g} mm")
        return None

    def augment(self) -> None:
        """Take :meth:`_updated_multiplier` for the next solve."""
        self.multiplier.x.array[self._contact_nodes] = self._updated_multiplier()

    def multiplier_values(self) -> np.ndarray | None:
        """What :meth:`restore_multiplier` takes back (None without a multiplier)."""
        return None if self.multiplier is None else self.multiplier.x.array.copy()

    def restore_multiplier(self, values: np.ndarray | None) -> None:
        if values is not None:
            self.multiplier.x.array[:] = values

    def nodal_pressure_and_gap(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(weights in mm^2 of the modelled body's measure, pressure in MPa, gap in mm) at the contact nodes this
        rank owns: the nodal rule the augmented contact is integrated with, so sum(weights * pressure) is the
        normal force. The energy ledger integrates the work of the pressure on the gap from them."""
        gap = self._node_gaps_mm()
        pressure = self._nodal_pressure(gap)
        owned = self._multiplier_owned
        return self._multiplier_weights[owned], pressure[owned], gap[owned]

    # -- outputs (totals over the modelled body, N and N mm) -------------------------------------------------
    def _sum(self, form) -> float:
        return self.problem.mesh.comm.allreduce(dolfinx.fem.assemble_scalar(form), op=MPI.SUM)

    def normal_forces_N(self) -> np.ndarray:
        """The normal contact's term of the residual as an assembled nodal vector (owned values, N): what a change of
        the contact model at a fixed state (a held line moving on with a crack front) changes."""
        if self._normal_vector_form is None:
            self._normal_vector_form = compile_form(self._normal_term, label="contact_normal_vector")
            self._normal_vector = dolfinx.fem.petsc.create_vector(self._normal_vector_form)
        vector = self._normal_vector
        with vector.localForm() as local:
            local.set(0.0)
        dolfinx.fem.petsc.assemble_vector(vector, self._normal_vector_form)
        vector.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        return vector.array.copy()

    def held_push_N(self) -> float:
        """The tool's push along the crack path on the tissue still held on it (modelled body, N). Collective."""
        if self._held_push_form is None:
            raise ValueError("contact: held_push_N needs a held line (push_held_tissue)")
        return self._sum(self._held_push_form)

    def force_on_body_N(self) -> np.ndarray:
        """Resultant of the contact tractions the tool exerts on the body (x, y)."""
        return np.array([self._sum(f) for f in self._force_forms])

    def normal_force_N(self) -> float:
        """Integral of the contact pressure (the magnitude of the normal part, whatever its direction)."""
        return self._sum(self._normal_form)

    def penalty_energy_Nmm(self) -> float:
        """The energy stored in the penalty's penetration (a function of the state). With a multiplier there is
        none: the contact traction is no function of the state alone, and the ledger integrates its work on the
        penetration from step to step (:meth:`nodal_pressure_and_gap`). Integrating the potential at fixed
        multiplier along the solves instead books the work of the algorithm's path (the tool moved with the body
        held, then the body relaxed), which is not the trapezoidal path of the tool's work: measured on a plate
        compression, a balance error 40 times the bound the tolerance sets."""
        if self.augmented:
            raise RuntimeError("contact: an augmented contact stores no penalty energy; integrate "
                               "nodal_pressure_and_gap() along the steps")
        return self._sum(self._energy_form)

    def contact_length_mm(self) -> float:
        """Reference length (mm) of the friction faces in contact with the tool (0 without friction faces)."""
        return self._sum(self._contact_length_form) if self._contact_length_form is not None else 0.0

    def friction_resultant_N(self) -> np.ndarray:
        return np.array([self._sum(f) for f in self.friction_resultant_forms]) if self.friction_resultant_forms \
            else np.zeros(2)

    def _setup_sampler(self) -> None:
        """The contact groups' FE nodes on this rank: a scalar space of the displacement's element (the
        multiplier's), the nodes' dofs in it, their reference coordinates and the unknown's x and y entries."""
        problem = self.problem
        fdim = problem.mesh.topology.dim - 1
        facets = np.unique(np.concatenate([problem.tagged.facets(g) for g in self.groups]))
        displacement = problem.space if problem.displacement_ufl is problem.unknown else problem.space.sub(0)
        self._node_space, x_map = displacement.sub(0).collapse()
        _, y_map = displacement.sub(1).collapse()
        nodes = np.asarray(dolfinx.fem.locate_dofs_topological(self._node_space, fdim, facets), dtype=np.int64)
        self._contact_nodes = nodes
        self._node_coordinates = self._node_space.tabulate_dof_coordinates()[nodes, :2]
        self._node_u_entries = (np.asarray(x_map)[nodes], np.asarray(y_map)[nodes])

    def boundary_displacements_mm(self) -> tuple[np.ndarray, np.ndarray]:
        """(reference coordinates, displacements) at the FE nodes of the contact groups on this rank."""
        values = self.problem.unknown.x.array
        return self._node_coordinates, np.column_stack([values[self._node_u_entries[0]],
                                                        values[self._node_u_entries[1]]])

    def _node_gaps_mm(self) -> np.ndarray:
        """The tool's signed distance at the contact nodes' current positions (this rank's)."""
        X, u = self.boundary_displacements_mm()
        position = X + u - np.asarray(self.offset_mm.value, dtype=float)[:2]
        gap, _, _ = self.tool.signed_distance(position[:, 0], position[:, 1], self.tip_y_mm, NUMPY_OPS)
        gap = np.array(gap, dtype=float)
        if self.held_line is not None:
            held = self.held_line.holds(X)
            gap[held] = self.tip_y_mm - position[held, 1]
        return gap

    def tool_outline_mm(self, x_range_mm: tuple[float, float], y_top_mm: float) -> list[np.ndarray]:
        """The tool's surface where it is now, in mesh coordinates, for x in ``x_range_mm`` and y up to
        ``y_top_mm`` (:func:`liverfx.geometry.tools.outline_mm`)."""
        from liverfx.geometry.tools import outline_mm

        offset = np.asarray(self.offset_mm.value, dtype=float)
        lines = outline_mm(self.tool, self.tip_y_mm, (x_range_mm[0] - offset[0], x_range_mm[1] - offset[0]),
                           y_top_mm - offset[1])
        return [line + offset[:2] for line in lines]

    def max_penetration_mm(self) -> float:
        """Largest penetration of a boundary FE node into the tool (0 if none), over all ranks."""
        gap = self._node_gaps_mm() if len(self._contact_nodes) else np.zeros(0)
        local = float(max(0.0, -np.min(gap, initial=0.0)))
        return self.problem.mesh.comm.allreduce(local, op=MPI.MAX)


class KarnoppShaftFriction:
    """Okamura 2004 eq. (4): friction force per unit contact length as a function of the needle velocity.

        f(v) = C_n + b_n |v|          for v <= -Delta_v/2
             = max(D_n, F_a)         for -Delta_v/2 < v <= 0
             = min(D_p, F_a)         for 0 < v < Delta_v/2
             = C_p + b_p v            for v >= Delta_v/2

    per unit length in N/mm, velocities in mm/s, C and D in N/mm, b in N s/mm^2 (Okamura Table I gives N/m and
    N s/m^2: divide by 1000 and 10^6). F_a is the sum of the other (non-frictional) forces on the needle per unit
    length, which the stick band balances. ``half_band_mm_s`` is Delta_v/2 (0.005 mm/s in the paper).

    Sign reading: the printed negative branch is C_n sgn(v) + b_n v, but Table I gives C_n and b_n negative
    (-11.96 N/m, -293.08 N s/m^2), so read literally the friction would be *positive* while the needle is
    withdrawn and would fall with speed. liverfx takes the branch as C_n + b_n |v|: with Table I the friction
    opposes withdrawal and grows with speed, mirroring the positive branch C_p + b_p v.
    """

    def __init__(self, *, C_n_N_mm: float, b_n_Ns_mm2: float, C_p_N_mm: float, b_p_Ns_mm2: float,
                 D_n_N_mm: float, D_p_N_mm: float, half_band_mm_s: float):
        if not half_band_mm_s > 0:
            raise ValueError(f"karnopp: half_band_mm_s must be positive, got {half_band_mm_s}")
        if not (D_n_N_mm <= 0 <= D_p_N_mm):
            raise ValueError(f"karnopp: need D_n_N_mm <= 0 <= D_p_N_mm, got {D_n_N_mm}, {D_p_N_mm}")
        self.C_n, self.b_n, self.C_p, self.b_p = C_n_N_mm, b_n_Ns_mm2, C_p_N_mm, b_p_Ns_mm2
        self.D_n, self.D_p, self.half_band = D_n_N_mm, D_p_N_mm, half_band_mm_s

    def per_length_N_mm(self, velocity_mm_s, applied_N_mm=0.0):
        v = np.asarray(velocity_mm_s, dtype=float)
        fa = np.broadcast_to(np.asarray(applied_N_mm, dtype=float), v.shape)
        out = np.where(v <= -self.half_band, self.C_n + self.b_n * np.abs(v),
                       np.where(v <= 0.0, np.maximum(self.D_n, fa),
                                np.where(v < self.half_band, np.minimum(self.D_p, fa),
                                         self.C_p + self.b_p * v)))
        return out if out.ndim else float(out)

    def force_N(self, velocity_mm_s, contact_length_mm, applied_N_mm=0.0):
        return self.per_length_N_mm(velocity_mm_s, applied_N_mm) * np.asarray(contact_length_mm, dtype=float)
