"""One small class that owns the PETSc SNES callbacks of a nonlinear problem F(u; v) = 0.

After dolfiny's ``snesproblem.py``: the residual and Jacobian forms are compiled once (through
:func:`liverfx.forms.compile_form`), PETSc options go in under a prefix so that several solvers can live in one
process and every option is overridable from the command line or ``PETSC_OPTIONS``, and the converged reason is
checked after every solve: a failed solve raises :class:`SolverDivergedError` naming the step.
"""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass, field

import dolfinx.fem
import dolfinx.fem.petsc
import numpy as np
import ufl
from mpi4py import MPI
from petsc4py import PETSc

from liverfx import _compat
from liverfx.forms import compile_form

#: Defaults; anything given in ``options=`` or already present in the PETSc options database under the
#: solver's prefix wins over them.
DEFAULT_OPTIONS: dict[str, object] = {
    "snes_type": "newtonls",
    "snes_linesearch_type": "basic",
    "snes_rtol": 1e-10,
    "snes_atol": 1e-12,
    "snes_stol": 0.0,
    "snes_max_it": 25,
    "ksp_type": "preonly",
    "pc_type": "lu",
    "pc_factor_mat_solver_type": "mumps",
}

_instance_counter = itertools.count()

#: Seed of the random state at which :meth:`SNESSolver.jacobian_is_symmetric` assembles (plus the rank).
SYMMETRY_PROBE_SEED = 20261223
#: |J_ij - J_ji| / ||J||_inf below which a Jacobian counts as symmetric: round-off is about 1e-16 (measured on the
#: node-release demo's 1124 Jacobians: ||J - J^T|| / ||J|| at most 4.7e-16, Frobenius).
SYMMETRY_TOLERANCE = 1e-10

#: The reasons for which SNES stops because it cannot reduce the residual further, not because the iteration
#: went wrong: at a residual already at its round-off level the line search finds no decrease and plain Newton
#: runs out of iterations.
STAGNATION_REASONS = (PETSc.SNES.ConvergedReason.DIVERGED_LINE_SEARCH, PETSc.SNES.ConvergedReason.DIVERGED_MAX_IT)

#: PETSc's SNESLineSearch types a solve can be asked to use instead of the options' (``SNESSolver.solve``)
LINE_SEARCH_TYPES = ("basic", "bt", "l2", "cp")


def _reason_name(reason: int) -> str:
    for name, value in vars(PETSc.SNES.ConvergedReason).items():
        if not name.startswith("_") and value == reason:
            return name
    return str(reason)


class SolverDivergedError(RuntimeError):
    """A nonlinear solve failed; ``label`` names the step, ``reason`` is the PETSc converged reason, or 0 for a
    solve SNES converged that was refused afterwards (an inverted element, a failed check, a contact its
    multiplier updates did not bring to its tolerance: ``label`` says which). The message gives the failed
    solve's iterations; ``iterations`` counts, once raised through
    :meth:`liverfx.solve.stepper.Stepper.attempt`, the attempt's earlier solves too (its augmentations)."""

    def __init__(self, label: str, reason: int, iterations: int, residual_norm: float):
        self.label = label
        self.reason = reason
        self.reason_name = _reason_name(reason)
        self.iterations = iterations
        self.residual_norm = residual_norm
        if reason == 0:  # SNES converged, and the solve was refused for what ``label`` says
            super().__init__(f"{label} (after {iterations} Newton iteration(s))")
        else:
            super().__init__(
                f"{label}: SNES did not converge ({self.reason_name}, reason {reason}) after {iterations} "
                f"iteration(s), residual norm {residual_norm:.3e}")


@dataclass
class SolveTimings:
    """Wall seconds per part of the solves so far (summed over calls)."""

    residual_assembly: float = 0.0
    jacobian_assembly: float = 0.0
    total: float = 0.0
    newton_iterations: int = 0
    solves: int = 0
    #: solves SNES gave up on whose final residual was at the round-off level (see SNESSolver.solve); like the
    #: other figures, counted in this process (a resumed run's from its resume)
    converged_at_roundoff: int = 0
    #: Jacobians expected symmetric (factorised by Cholesky) that were not, and were factorised by LU
    unsymmetric_jacobians: int = 0
    extra: dict = field(default_factory=dict)

    @property
    def linear_solve_and_overhead(self) -> float:
        return self.total - self.residual_assembly - self.jacobian_assembly


class SNESSolver:
    """Newton solver for ``residual(u; v) = 0`` with Dirichlet conditions ``bcs``.

    ``residual`` is a UFL form linear in a test function; the Jacobian is its Gateaux derivative in ``u``
    unless given. ``prefix`` namespaces the PETSc options (``-{prefix}snes_rtol`` and so on).
    """

    def __init__(self, residual: ufl.Form, u: dolfinx.fem.Function, bcs: list | None = None, *,
                 jacobian: ufl.Form | None = None, quadrature_degree: int | None = None,
                 prefix: str | None = None, options: dict | None = None):
        self.u = u
        self.bcs = list(bcs or [])
        if jacobian is None:
            jacobian = ufl.derivative(residual, u, ufl.TrialFunction(u.function_space))
        self.residual_form = compile_form(residual, quadrature_degree=quadrature_degree, label="residual")
        self.jacobian_form = compile_form(jacobian, quadrature_degree=quadrature_degree, label="jacobian")
        self.prefix = prefix if prefix is not None else f"liverfx_{next(_instance_counter)}_"
        if not self.prefix.endswith("_"):
            raise ValueError(f"PETSc option prefix {self.prefix!r} must end with '_'")

        self._b = dolfinx.fem.petsc.create_vector(self.residual_form)
        self._A = dolfinx.fem.petsc.create_matrix(self.jacobian_form)
        self._x = self._b.duplicate()  # the iterate; copied into u inside the callbacks
        self.timings = SolveTimings()
        self._extra_load: PETSc.Vec | None = None  # see set_extra_load
        self._extra_load_on = False
        self._lifting = True

        self._set_options(options or {})
        self.snes = self._new_snes(self.prefix)
        #: SNES objects that differ from ``snes`` in their line search only, made at their first use (petsc4py
        #: 3.18 cannot change a SNES's line search once set up): same callbacks, vectors and options
        self._other_line_searches: dict[str, PETSc.SNES] = {}
        #: the residual norm the last solve started from
        self.initial_residual_norm = float("nan")

    def _new_snes(self, prefix: str) -> PETSc.SNES:
        snes = PETSc.SNES().create(self.u.function_space.mesh.comm)
        snes.setOptionsPrefix(prefix)
        snes.setFunction(self._assemble_residual, self._b)
        snes.setJacobian(self._assemble_jacobian, self._A)
        snes.setFromOptions()
        snes.getKSP().setFromOptions()
        snes.setConvergenceHistory(reset=True)
        return snes

    def _set_options(self, options: dict) -> None:
        database = PETSc.Options()
        merged = {**DEFAULT_OPTIONS, **options}
        if merged.get("pc_type") not in ("lu", "cholesky"):  # the factor package means nothing (PETSc warns) else
            merged.pop("pc_factor_mat_solver_type", None)
        self._options_set_here = []
        for key, value in merged.items():
            name = self.prefix + key
            if key in options or not database.hasName(name):
                database.setValue(name, value)
                self._options_set_here.append(name)
        #: every option under the prefix, given here, a default or already in the database (PETSC_OPTIONS): a
        #: SNES with another line search copies them
        self._options_in_force = {name[len(self.prefix):]: value for name, value in database.getAll().items()
                                  if name.startswith(self.prefix)}
        #: the factorisation is liverfx's own (MUMPS's LU), which factorise_symmetric may change to Cholesky: no
        #: factorisation option given here (a new factor object would not see them: they are released after the
        #: first solve) and no pc_type or factor package in the database
        self._default_factorisation = (
            not any(key.startswith(("pc_", "mat_mumps_")) for key in options)
            and all(self.prefix + key in self._options_set_here for key in ("pc_type", "pc_factor_mat_solver_type")))
        self.symmetric_factorisation = False

    # -- callbacks -------------------------------------------------------------------------------------------
    def take_last_iterate(self) -> None:
        """Set ``u`` to the last solve's last Newton iterate (after a failed solve ``u`` is where it started)."""
        self._update_u(self._x)

    def _update_u(self, x: PETSc.Vec) -> None:
        x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        x.copy(_compat.petsc_vec(self.u))
        self.u.x.scatter_forward()

    def _assemble_residual(self, snes, x: PETSc.Vec, b: PETSc.Vec) -> None:
        start = time.perf_counter()
        self._update_u(x)
        with b.localForm() as b_local:
            b_local.set(0.0)
        dolfinx.fem.petsc.assemble_vector(b, self.residual_form)
        if self._lifting:
            _compat.apply_lifting(b, [self.jacobian_form], [self.bcs], [x], -1.0)
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        if self._extra_load_on:
            b.axpy(-1.0, self._extra_load)
        _compat.set_bc(b, self.bcs, x, -1.0)
        self.timings.residual_assembly += time.perf_counter() - start

    def _assemble_jacobian(self, snes, x: PETSc.Vec, A: PETSc.Mat, P: PETSc.Mat) -> None:
        start = time.perf_counter()
        A.zeroEntries()
        dolfinx.fem.petsc.assemble_matrix(A, self.jacobian_form, self.bcs)
        A.assemble()
        if self.symmetric_factorisation and not self._symmetric(A):
            # Cholesky reads one triangle: an unsymmetric Jacobian would make Newton's step wrong. LU until the
            # caller asks again (the stepper does before each attempt, so an attempt depends on its state only).
            self.factorise_symmetric(False)
            self.timings.unsymmetric_jacobians += 1
        self.timings.jacobian_assembly += time.perf_counter() - start

    # -- nodal loads that are not forms ---------------------------------------------------------------------
    def set_extra_load(self, owned_values, scale: float = 1.0) -> None:
        """Subtract ``scale`` x ``owned_values`` (one value per owned dof, in the order of the solver's vectors)
        from the residual of the solves that follow, until :meth:`clear_extra_load`: nodal forces that are not
        forms, e.g. a released constraint's reaction relaxing to zero during a crack release."""
        if self._extra_load is None:
            self._extra_load = self._b.duplicate()
        self._extra_load.array[:] = owned_values
        self._extra_load.scale(scale)
        self._extra_load_on = True

    def clear_extra_load(self) -> None:
        self._extra_load_on = False

    # -- solve -----------------------------------------------------------------------------------------------
    def solve(self, label: str = "solve", *, absolute_tolerance: float | None = None,
              line_search: str | None = None) -> int:
        """Solve from the current ``u``; returns the Newton iterations, raises if SNES did not converge.

        ``line_search``: one of :data:`LINE_SEARCH_TYPES` for this solve instead of the options' (the same
        options otherwise; with liverfx's own factorisation its Jacobians are factorised by LU, whatever
        :meth:`factorise_symmetric` chose for the main SNES).

        ``absolute_tolerance``: a residual norm that counts as converged in this solve, when larger than the
        options' snes_atol. A solve that starts next to a solution (after a contact multiplier update) would
        otherwise be asked for rtol times its own small initial residual, below round-off.
        On failure ``u`` is left at the last iterate; callers that retry (the stepper) restore it themselves.

        A solve that stagnates (:data:`STAGNATION_REASONS`) is converged when its final residual meets the
        absolute tolerance or every entry lies within its row's round-off (:meth:`_within_roundoff`, J the last
        Newton iteration's Jacobian): SNES does not test its tolerances after a failed line search, and in a
        stiff problem (a contact penalty, millimetre units) the residual's floor lies above snes_atol = 1e-12.
        """
        start = time.perf_counter()
        snes = self._snes_with(line_search)
        _compat.petsc_vec(self.u).copy(self._x)
        self._lifting = self._boundary_values_change()
        tolerances = snes.getTolerances()
        if absolute_tolerance is not None and absolute_tolerance > tolerances[1]:
            snes.setTolerances(atol=float(absolute_tolerance))
        try:
            snes.solve(None, self._x)
        finally:
            snes.setTolerances(*tolerances)
        history = snes.getConvergenceHistory()[0]
        self.initial_residual_norm = float(history[0]) if len(history) else float("nan")
        # Everything (MUMPS options included) has been read by the first solve's set-up: give the options back,
        # so that hundreds of solvers in one process (fitting, tests) do not fill PETSc's database (512 entries
        # in PETSc 3.18).
        self._release_options()
        reason = snes.getConvergedReason()
        iterations = snes.getIterationNumber()
        self.timings.total += time.perf_counter() - start
        self.timings.newton_iterations += iterations
        self.timings.solves += 1
        if reason <= 0:
            if not self._stagnated_at_a_solution(snes, reason, absolute_tolerance):
                raise SolverDivergedError(label, reason, iterations, snes.getFunctionNorm())
            self.timings.converged_at_roundoff += 1
        self._update_u(self._x)
        return iterations

    def _snes_with(self, line_search: str | None) -> PETSc.SNES:
        if line_search is None or line_search == self._options_in_force["snes_linesearch_type"]:
            return self.snes
        if line_search not in LINE_SEARCH_TYPES:
            raise ValueError(f"line search {line_search!r}: not one of {', '.join(LINE_SEARCH_TYPES)}")
        if line_search not in self._other_line_searches:
            prefix = f"{self.prefix}{line_search}_"
            options = {**self._options_in_force, "snes_linesearch_type": line_search}
            if self._default_factorisation:  # LU, whatever factorise_symmetric made of the main one
                options.update(pc_type="lu", pc_factor_mat_solver_type=DEFAULT_OPTIONS["pc_factor_mat_solver_type"])
            database = PETSc.Options()
            for key, value in options.items():
                database.setValue(prefix + key, value)
            # given back after its first solve, as the main SNES's are: MUMPS reads its options at that set-up
            self._options_set_here += [prefix + key for key in options]
            try:
                self._other_line_searches[line_search] = self._new_snes(prefix)
            except BaseException:
                self._release_options()
                raise
        return self._other_line_searches[line_search]

    def _stagnated_at_a_solution(self, snes: PETSc.SNES, reason: int, absolute_tolerance: float | None) -> bool:
        if reason not in STAGNATION_REASONS:
            return False
        self._assemble_residual(snes, self._x, self._b)  # SNES's stored norm may be a line search trial's
        if self._b.norm() <= max(snes.getTolerances()[1], absolute_tolerance or 0.0):
            return True
        return self._within_roundoff(self._A, self._x, self._b)

    @staticmethod
    def _within_roundoff(A: PETSc.Mat, x: PETSc.Vec, residual: PETSc.Vec) -> bool:
        """Whether every entry of ``residual`` lies within the rounding error of its row, |R_i| <= n_i eps
        sum_j |J_ij| ||u||_inf (n_i the row's entries: the standard bound for a sum of n_i terms, the row's terms
        about J_ij u_j). Row by row, so that the penalty rows' large entries do not excuse the tissue's: a bound
        on the norm with ||J||_inf accepted a contact solve cycling at 3.4e-7 whose neighbours converged to 6e-14.
        Measured on a 5 mm needle's 140 stagnated solves: max_i |R_i| / (eps sum_j |J_ij| ||u||_inf) at most 0.44
        for the 28 at their floor (n_i is 12 to 24), at least 1.5e7 for the others. Collective."""
        indptr, _, values = A.getValuesCSR()
        counts = np.diff(indptr)
        rows = np.repeat(np.arange(len(counts)), counts)
        row_sums = np.bincount(rows, weights=np.abs(values), minlength=len(counts))
        floor = counts * np.finfo(float).eps * row_sums * x.norm(PETSc.NormType.NORM_INFINITY)
        local = bool(np.all(np.abs(residual.getArray(readonly=True)) <= floor))
        return bool(A.getComm().tompi4py().allreduce(local, op=MPI.LAND))

    # -- the factorisation ----------------------------------------------------------------------------------
    @staticmethod
    def _symmetric(A: PETSc.Mat, tolerance: float = SYMMETRY_TOLERANCE) -> bool:
        """|A_ij - A_ji| <= tolerance ||A||_inf for every entry (False when A is not finite), the same on every
        rank (PETSc leaves the off-process blocks' verdict unreduced). About 0.5 ms for the node-release demo's
        Jacobian (3902 dofs, one rank), against the 3 ms Cholesky saves on it."""
        finite = np.isfinite(A.norm(PETSc.NormType.NORM_FROBENIUS))  # NaN survives this norm, not NORM_INFINITY
        local = bool(finite and A.isSymmetric(tolerance * A.norm(PETSc.NormType.NORM_INFINITY)))
        return bool(A.getComm().tompi4py().allreduce(local, op=MPI.LAND))

    def jacobian_is_symmetric(self, amplitude: float) -> bool:
        """Whether the Jacobian is symmetric (to SYMMETRY_TOLERANCE relative to its norm), assembled at a random
        state of the unknown (entries uniform in +-``amplitude``, seeded): away from the reference state, where
        every law's nonlinearity shows. ``u`` is restored; a state where the Jacobian is not finite (an inverted
        element) counts as not symmetric. Collective."""
        saved = self.u.x.array.copy()
        comm = self.u.function_space.mesh.comm
        self.u.x.array[:] = amplitude * np.random.default_rng(SYMMETRY_PROBE_SEED + comm.rank).uniform(
            -1.0, 1.0, saved.size)
        self.u.x.scatter_forward()  # ghosts take their owners' values
        try:
            self._A.zeroEntries()
            dolfinx.fem.petsc.assemble_matrix(self._A, self.jacobian_form, self.bcs)
            self._A.assemble()
        finally:
            self.u.x.array[:] = saved
        return self._symmetric(self._A)

    def factorise_symmetric(self, symmetric: bool) -> None:
        """Factorise the Jacobian by Cholesky (MUMPS's LDL^T, symmetric indefinite: it reads one triangle) when
        the caller vouches that it is ``symmetric``, by LU otherwise. Cholesky halves the factorisation's work:
        on the node-release demo's Jacobian (3902 dofs) a factorisation and solve took 6.7 ms against 9.8 ms for LU
        on one rank, 5.1 ms against 10.8 ms on two. Each Jacobian factorised so is checked; one found
        unsymmetric is factorised by LU, and so is every one after it until the next call. Only liverfx's default
        factorisation is changed: with a pc_ or mat_mumps_ option given here, or a pc_type or factor package in
        PETSc's options database, the factorisation stays as PETSc was told."""
        symmetric = bool(symmetric)
        if not self._default_factorisation or symmetric == self.symmetric_factorisation:
            return
        pc = self.snes.getKSP().getPC()
        pc.setType("cholesky" if symmetric else "lu")
        pc.setFactorSolverType(DEFAULT_OPTIONS["pc_factor_mat_solver_type"])
        self.symmetric_factorisation = symmetric

    def solve_tangent(self, load_forms: list, out: list) -> None:
        """Solve K w_i = -f_i at the converged ``u`` for each compiled linear form f_i of ``load_forms``, with
        w_i = 0 on every constrained dof (the constraints' values do not depend on what f_i differentiates):
        the direct sensitivities du/dp = -K^-1 dR/dp. ``out`` are Functions on ``u``'s space. One Jacobian
        assembly and factorisation serve every right-hand side."""
        self._update_u(_compat.petsc_vec(self.u))
        self._assemble_jacobian(None, self._x, self._A, self._A)
        ksp = self.snes.getKSP()
        ksp.setOperators(self._A)
        rhs, solution = self._b.duplicate(), self._b.duplicate()
        try:
            for form, function in zip(load_forms, out):
                with rhs.localForm() as local:
                    local.set(0.0)
                dolfinx.fem.petsc.assemble_vector(rhs, form)
                rhs.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
                rhs.scale(-1.0)
                _compat.set_bc(rhs, self.bcs, None, 0.0)
                ksp.solve(rhs, solution)
                if ksp.getConvergedReason() <= 0:
                    raise SolverDivergedError("tangent solve", ksp.getConvergedReason(), ksp.getIterationNumber(),
                                              rhs.norm())
                solution.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
                solution.copy(_compat.petsc_vec(function))
                function.x.scatter_forward()
        finally:
            rhs.destroy()
            solution.destroy()

    def _boundary_values_change(self) -> bool:
        """Whether the start of this solve violates a boundary condition. Only then is the lifting term
        J (g - x) of the residual non-zero: once x = g on the constrained rows, Newton's updates are zero there
        and it stays zero. Skipping it saved 16 % of a crack-loop run (it computes the element matrices of every
        cell on a Dirichlet boundary, for each residual), and the loop's constraints are homogeneous."""
        if not self.bcs:
            return False
        mismatch = self._b.duplicate()
        with mismatch.localForm() as local:
            local.set(0.0)
        _compat.set_bc(mismatch, self.bcs, self._x, 1.0)
        change = mismatch.norm(PETSc.NormType.NORM_INFINITY) > 0.0
        mismatch.destroy()
        return bool(change)

    def destroy(self) -> None:
        """Free the PETSc objects now instead of at garbage collection (many solvers in one process)."""
        for obj in (self.snes, *self._other_line_searches.values(), self._A, self._b, self._x, self._extra_load):
            if obj is not None:
                obj.destroy()
        self._release_options()

    def _release_options(self) -> None:
        database = PETSc.Options()
        for name in self._options_set_here:  # leave the options database as it was found
            database.delValue(name)
        self._options_set_here = []
