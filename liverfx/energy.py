"""Energy bookkeeping of a quasi-static run with a rigid tool, measured independently term by term.

At every committed (sub)step n -> n+1, with the unknown's change d = x_{n+1} - x_n (all dofs):

- tool work         W_tool += (F_n + F_{n+1}) / 2 * (depth_{n+1} - depth_n)           (contact force on the tool)
- internal work     W_int  += (f_n + f_{n+1}) . d / 2,  f = assembled internal virtual work (stress power,
                    trapezoidal): stored elastic energy plus viscous dissipation, Gokgol's "viscoelastic work"
- constraint work   W_bc   += (r_n + r_{n+1}) . d / 2,  r = the whole residual (internal minus external virtual
                    work) without boundary conditions, so r is the force a Dirichlet condition exerts (it balances
                    the residual at its dofs): zero work on fixed dofs, the punch's work on
                    prescribed dofs, and minus the energy a node release frees (the reaction relaxes from r to 0
                    while the node moves: the virtual-crack-closure estimate of the release energy; a held
                    line's push and the penalty energy its move removes count with it, see model_changed)
- penalty energy    U_c (exact, at the current state); with an augmented Lagrangian, whose multiplier makes the
                    contact traction no function of the state alone, the work done on the penetration instead:
                    U_c += sum_i w_i (p_n + p_{n+1})_i / 2 (g_n - g_{n+1})_i over the contact nodes (the nodal
                    rule the augmented contact is integrated with), trapezoidal like the rest
- friction work     W_fric += -(q_n + q_{n+1}) . d / 2 + (Q_n + Q_{n+1}) . (o_{n+1} - o_n) / 2, q the assembled friction
                    tractions on the body, Q their resultant, o the tool's position: the work friction takes from
                    the tool minus what it gives to the body, trapezoidal like the rest

Balance: W_tool + W_bc = W_int + U_c + W_fric. The two sides come from different integrals (boundary tractions
times the tool's motion, volume stresses times the strain change, the penalty energy), so their mismatch measures
the time-discretisation and solver error, and a missing or mis-signed term shows at once.

All values are for the modelled body (a symmetric half counts once); ``symmetry_factor`` scales reported totals.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import dolfinx.fem
import dolfinx.fem.petsc
import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

from liverfx import _compat
from liverfx.forms import compile_form


@dataclass
class EnergyTotals:
    tool_work_Nmm: float = 0.0
    internal_work_Nmm: float = 0.0
    constraint_work_Nmm: float = 0.0
    penalty_energy_Nmm: float = 0.0
    friction_work_Nmm: float = 0.0
    release_energy_Nmm: float = 0.0  # energy freed by node releases (>= 0), part of -constraint_work
    history: list = field(default_factory=list)

    @property
    def balance_error_Nmm(self) -> float:
        return (self.tool_work_Nmm + self.constraint_work_Nmm - self.internal_work_Nmm - self.penalty_energy_Nmm -
                self.friction_work_Nmm)


class EnergyLedger:
    """Keeps :class:`EnergyTotals` of ``problem`` driven by ``contact`` (or by Dirichlet data alone).

    ``tool_force_N()`` and ``tool_depth_mm()`` are callables giving the reported tool force (positive into the
    tissue) and depth; for a Dirichlet-driven punch pass ``None`` and the work shows up as constraint work.
    Register :meth:`commit` in the Stepper's ``on_commit`` *before* the contact's own commit.
    """

    def __init__(self, problem, *, contact=None, tool_force_N=None, tool_depth_mm=None, symmetry_factor=1.0):
        self.problem, self.contact = problem, contact
        self._integrates_contact = contact is not None and getattr(contact, "augmented", False)
        self.tool_force_N, self.tool_depth_mm = tool_force_N, tool_depth_mm
        self.symmetry_factor = float(symmetry_factor)
        self._internal_form = compile_form(problem.residual_internal_only(), label="internal_force")
        # r = internal + boundary terms: only the (cheap) boundary part is assembled on top of the internal force.
        boundary = problem.residual_boundary_terms()
        self._boundary_form = compile_form(boundary, label="boundary_vector") if boundary is not None else None
        self._internal = dolfinx.fem.petsc.create_vector(self._internal_form)
        self._residual = self._internal.duplicate()
        self._state = self._internal.duplicate()
        self._change = self._internal.duplicate()
        self.totals = EnergyTotals()
        self._previous = None  # (internal vector, residual vector, state, tool force, depth, friction, interface)
        self._pending = None  # increments along an uncommitted path of solves (a crack release)
        self.snapshot()

    def reset(self) -> None:
        """No work booked; the reference is the current (reset) state."""
        self.totals = EnergyTotals()
        self._previous = None
        self._pending = None
        self.snapshot()

    def _assemble(self, form, vector: PETSc.Vec) -> PETSc.Vec:
        with vector.localForm() as local:
            local.set(0.0)
        dolfinx.fem.petsc.assemble_vector(vector, form)
        vector.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        return vector

    def _measure(self):
        internal = self._assemble(self._internal_form, self._internal).copy()
        residual = internal.copy()
        if self._boundary_form is not None:
            residual.axpy(1.0, self._assemble(self._boundary_form, self._residual))
        state = _compat.petsc_vec(self.problem.unknown).copy()
        force = self.tool_force_N() if self.tool_force_N else 0.0
        depth = self.tool_depth_mm() if self.tool_depth_mm else 0.0
        friction = None
        if self.contact is not None and self.contact.friction_vector_form is not None:
            vector = dolfinx.fem.petsc.create_vector(self.contact.friction_vector_form)
            friction = (self._assemble(self.contact.friction_vector_form, vector),
                        self.contact.friction_resultant_N(), np.array(self.contact.offset_mm.value, dtype=float))
        interface = self.contact.nodal_pressure_and_gap() if self._integrates_contact else None
        return internal, residual, state, force, depth, friction, interface

    def snapshot(self) -> None:
        """Take the current (converged, committed) state as the reference of the next increment."""
        self._take_as_reference(self._measure())

    def _take_as_reference(self, measured) -> None:
        if self._previous is not None:  # begin_path keeps its own copies
            for v in self._previous[:3]:
                v.destroy()
        self._previous = measured

    def increment(self) -> dict:
        """Energy increments from the reference state to the current one (nothing is stored)."""
        result, measured = self._measured_increment()
        for v in measured[:3]:
            v.destroy()
        if measured[5] is not None:
            measured[5][0].destroy()
        return result

    def _measured_increment(self):
        """:meth:`increment` and the current state's measurement, which a caller that moves the reference to
        this state takes as it is (measuring it again, a bulk assembly, would give the same vectors)."""
        internal0, residual0, state0, force0, depth0, friction0, interface0 = self._previous
        measured = self._measure()
        internal1, residual1, state1, force1, depth1, friction1, interface1 = measured
        change = state1.copy()
        change.axpy(-1.0, state0)
        result = {
            "tool_work_Nmm": 0.5 * (force0 + force1) * (depth1 - depth0),
            "internal_work_Nmm": self._trapezoid(internal0, internal1, change),
            "constraint_work_Nmm": self._trapezoid(residual0, residual1, change),
            "penalty_energy_Nmm": (self._interface_work(interface0, interface1) if self._integrates_contact else
                                   self.contact.penalty_energy_Nmm() if self.contact else 0.0),
            "friction_work_Nmm": self._friction_work(friction0, friction1, change),
            "tool_force_N": force1,
            "depth_mm": depth1,
        }
        change.destroy()
        return result, measured

    @staticmethod
    def _trapezoid(force0: PETSc.Vec, force1: PETSc.Vec, change: PETSc.Vec) -> float:
        """(force0 + force1) / 2 . change: the trapezoidal work of a nodal force vector over a change of state."""
        total = force0.copy()
        total.axpy(1.0, force1)
        work = 0.5 * total.dot(change)
        total.destroy()
        return work

    def _interface_work(self, interface0, interface1) -> float:
        (weights, p0, g0), (_, p1, g1) = interface0, interface1
        local = float(np.sum(weights * 0.5 * (p0 + p1) * (g0 - g1)))
        return self.problem.mesh.comm.allreduce(local, op=MPI.SUM)

    @staticmethod
    def _friction_work(friction0, friction1, change) -> float:
        if friction0 is None or friction1 is None:
            return 0.0
        (q0, Q0, o0), (q1, Q1, o1) = friction0, friction1
        q = q0.copy()
        q.axpy(1.0, q1)
        body = 0.5 * q.dot(change)
        q.destroy()
        return float(-body + 0.5 * np.dot(Q0 + Q1, o1 - o0))

    # -- paths of uncommitted solves (crack release in substeps) ---------------------------------------------
    def begin_path(self) -> None:
        self._pending = {"start": [v.copy() for v in self._previous[:3]] + list(self._previous[3:]), "sum": {},
                         "model_change_work_Nmm": 0.0, "first_reference": None}

    # -- the Stepper's update observer: work along the solves of one attempt ---------------------------------
    def before_update(self) -> None:
        """A solve converged and an update (a cohesive law's damage) follows at the same tool position: book
        the work since the reference as pending, measured with the law as the solve saw it."""
        if self._pending is None:
            self.begin_path()
        self.path_step()

    def after_update(self) -> None:
        """The update changed the forces at the same state: they are the next solve's start."""
        self.snapshot()

    def updates_abandoned(self) -> None:
        self.discard_path()

    def state_penalty_energy_Nmm(self) -> float | None:
        """The contact's penalty energy at the current state, where it is a function of the state (None with a
        multiplier, or without contact)."""
        return self.contact.penalty_energy_Nmm() if self.contact is not None and not self._integrates_contact \
            else None

    def model_changed(self, contact_change_N: np.ndarray, penalty_energy_before_Nmm: float | None) -> None:
        """The contact's normal forces changed at the reference state by ``contact_change_N`` (owned nodal values,
        N): a release moved a held line on with the crack front. The reference residual takes the change, so the
        path's first trapezoid starts from the forces that act once the stations are free (friction starting on
        freed faces stays out: its work is friction's), and the penalty energy the move removed at that state
        (from ``penalty_energy_before_Nmm``, :meth:`state_penalty_energy_Nmm` before the change) is booked as
        constraint work, freed like the work of a relaxing reaction. Only within a path (:meth:`begin_path`)."""
        if self._pending is None:
            raise RuntimeError("energy: model_changed() outside a path of solves (call begin_path() first)")
        self._previous[1].array[:] += contact_change_N
        if penalty_energy_before_Nmm is not None:
            work = self.state_penalty_energy_Nmm() - penalty_energy_before_Nmm
            total = self._pending["sum"]
            total["constraint_work_Nmm"] = total.get("constraint_work_Nmm", 0.0) + work
            self._pending["model_change_work_Nmm"] += work

    def release_load_N(self, freed_dofs: np.ndarray, contact_change_N: np.ndarray | None = None) -> np.ndarray:
        """Within a path (:meth:`begin_path`), the owned nodal forces (N) that keep the committed state in
        equilibrium once a release has freed the local dofs ``freed_dofs``: the held condition's reaction there
        (the residual without boundary conditions at the committed state), plus ``contact_change_N`` (owned), what
        the release changed in the contact's normal forces (a held line's push that moved on with the front: on
        the freed stations, and on the new front's node, whose facets left the line). Relaxed to zero along the
        path, its work is the energy the release frees. Friction that starts on freed faces is not part of it:
        its work is friction's."""
        committed = self._pending["start"][1].array
        load = np.zeros_like(committed)
        owned = freed_dofs[freed_dofs < load.size]
        load[owned] = committed[owned]
        if contact_change_N is not None:
            load += contact_change_N
        return load

    def path_step(self) -> dict:
        """Book the increment since the last path step as pending and move the reference to the current state."""
        if self._pending["first_reference"] is None:  # the residual and state the path starts from
            self._pending["first_reference"] = (self._previous[1].copy(), self._previous[2].copy())
        step, measured = self._measured_increment()
        total = self._pending["sum"]
        for key in ("tool_work_Nmm", "internal_work_Nmm", "constraint_work_Nmm", "friction_work_Nmm") + \
                (("penalty_energy_Nmm",) if self._integrates_contact else ()):
            total[key] = total.get(key, 0.0) + step[key]
        self._take_as_reference(measured)
        return dict(total)

    def path_release_energy_Nmm(self) -> float:
        """Energy the pending path freed (whole body): minus its constraint work, the work a released node's
        load does while it relaxes to zero, and with a held line the penalty energy its move removed
        (:meth:`model_changed`)."""
        work = float(self._pending["sum"].get("constraint_work_Nmm", 0.0)) if self._pending is not None else 0.0
        return -self.symmetry_factor * work

    def path_one_trapezoid_release_energy_Nmm(self) -> float:
        """The energy the pending path freed as one trapezoid from its start to its current end would give it:
        the value a path solved in one substep to the same end books. Beside :meth:`path_release_energy_Nmm`
        (the same integral over the path's substeps) it gives the path's own Richardson estimate of its
        trapezoidal error (:meth:`liverfx.release.ReleaseController.keeps_path`)."""
        if self._pending is None or self._pending["first_reference"] is None:
            raise RuntimeError("energy: no path step taken since begin_path()")
        residual0, state0 = self._pending["first_reference"]
        residual1, state1 = self._previous[1], self._previous[2]
        change = state1.copy()
        change.axpy(-1.0, state0)
        work = self._pending["model_change_work_Nmm"] + self._trapezoid(residual0, residual1, change)
        change.destroy()
        return -self.symmetry_factor * float(work)

    def _drop_pending(self, *, keep_start: bool = False) -> None:
        """Free the pending path's vectors (its start's too unless ``keep_start``: it became the reference)."""
        for v in () if keep_start else self._pending["start"][:3]:
            v.destroy()
        for v in self._pending["first_reference"] or ():
            v.destroy()
        self._pending = None

    def book_release(self, freed_Nmm: float) -> None:
        """Count ``freed_Nmm`` (whole body) as energy freed by a node release."""
        self.totals.release_energy_Nmm += freed_Nmm / self.symmetry_factor

    def discard_path(self) -> None:
        if self._pending is not None:
            for v in self._previous[:3]:
                v.destroy()
            self._previous = tuple(self._pending["start"])
            self._drop_pending(keep_start=True)

    def commit(self, t_s: float | None = None) -> dict:
        """Add the increment since the last commit (and any pending path) to the totals; move the reference."""
        step, measured = self._measured_increment()
        if self._pending is not None:
            for key, value in self._pending["sum"].items():
                step[key] += value
            self._drop_pending()
        totals = self.totals
        totals.tool_work_Nmm += step["tool_work_Nmm"]
        totals.internal_work_Nmm += step["internal_work_Nmm"]
        totals.constraint_work_Nmm += step["constraint_work_Nmm"]
        if self._integrates_contact:
            totals.penalty_energy_Nmm += step["penalty_energy_Nmm"]
        else:
            totals.penalty_energy_Nmm = step["penalty_energy_Nmm"]
        totals.friction_work_Nmm += step["friction_work_Nmm"]
        totals.history.append({"time_s": t_s, **step})
        self._take_as_reference(measured)
        return step

    def checkpoint_state(self) -> dict:
        """The totals booked so far (JSON); the reference state is measured again on restoring."""
        if self._pending is not None:
            raise RuntimeError("energy ledger: a release path is pending; checkpoint between steps")
        return dataclasses.asdict(self.totals)

    def restore_checkpoint_state(self, state: dict) -> None:
        """The totals of :meth:`checkpoint_state`, and the restored problem (and contact) as the reference of
        the next increment: the same measure the uninterrupted run took after its commit."""
        self.totals = EnergyTotals(**{**state, "history": [dict(h) for h in state["history"]]})
        self._pending = None
        self.snapshot()

    def scaled(self) -> dict:
        """Totals for the whole body (N mm)."""
        s, t = self.symmetry_factor, self.totals
        return {"tool_work_Nmm": s * t.tool_work_Nmm, "internal_work_Nmm": s * t.internal_work_Nmm,
                "constraint_work_Nmm": s * t.constraint_work_Nmm, "penalty_energy_Nmm": s * t.penalty_energy_Nmm,
                "friction_work_Nmm": s * t.friction_work_Nmm, "release_energy_Nmm": s * t.release_energy_Nmm,
                "balance_error_Nmm": s * t.balance_error_Nmm}
