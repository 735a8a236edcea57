"""A 2-D solid problem: mesh with named tags, dimension mode, one constitutive law, loads in fem.Constant.

The problem owns the unknown, the quadrature store of the law's internal variables and the residual; solving and
time stepping are :mod:`liverfx.solve`'s business. Formulations:

- ``displacement``: P``degree`` displacement (P2 by default: P1 locks for nearly incompressible tissue);
- ``mixed``: Taylor-Hood P2 displacement / P1 pressure, from the perturbed-Lagrangian energy
  W_iso(F) + p (J - 1) - p^2 / (2 kappa), for elastic laws that split into isochoric and volumetric parts.

Plane stress needs H33. A law with ``plane_stress_out_of_plane(trace)`` (the small-strain laws) gives it in
closed form from the in-plane strain. Any other law (finite strain, Prony around one) gets H33 as a further
unknown field in DG ``degree - 1``, the polynomial space of the in-plane gradient of P``degree``, discontinuous
because P33 = 0 is a pointwise condition with no derivative of H33 in it. The residual's int P : grad v then
contains int P33 dh33 t dx, the weak form of P33 = 0. The displacement formulation then has the mixed space
[P``degree`` vector, DG scalar]; ``displacement_ufl``, ``test_displacement`` and ``displacement_space`` stay
the displacement.
"""

from __future__ import annotations

import dolfinx.fem
import numpy as np
import ufl
from mpi4py import MPI

from liverfx import _compat
from liverfx.boundary import constant, fix_component, prescribe_component
from liverfx.forms import compile_form
from liverfx.kinematics import Kinematics
from liverfx.materials.hyperelastic import deviatoric_invariants
from liverfx.quadrature import QuadratureStore

FORMULATIONS = ("displacement", "mixed")


def global_dof_count(space) -> int:
    """Degrees of freedom of ``space`` over all ranks (blocks counted)."""
    return int(space.dofmap.index_map.size_global * space.dofmap.index_map_bs)


def default_quadrature_degree(degree: int, mode: str) -> int:
    """Degree 2(p-1) integrates a linear-elastic stiffness exactly; nonlinear laws and the axisymmetric u_r/r
    and 2 pi r factors need more: 2p is used (2p + 1 in axisymmetry, for the extra factor r), and
    tests/test_convergence.py checks that results change by less than 1e-6 when it is raised."""
    return 2 * degree if mode != "axisymmetric" else 2 * degree + 1


class SolidProblem:
    def __init__(self, tagged, mode: str, law, *, thickness_mm: float = 1.0, degree: int = 2,
                 formulation: str = "displacement", quadrature_degree: int | None = None):
        if formulation not in FORMULATIONS:
            raise ValueError(f"formulation {formulation!r} is not one of {FORMULATIONS}")
        self.tagged, self.mesh, self.law = tagged, tagged.mesh, law
        # The law's parameters become fem.Constants before any form is built: new values need no compilation.
        if hasattr(law, "use_constants"):
            law.use_constants(self.mesh)
        self.kinematics = Kinematics(self.mesh, mode, thickness_mm)
        self.degree, self.formulation = degree, formulation
        self.quadrature_degree = quadrature_degree or default_quadrature_degree(degree, mode)
        self.time = constant(self.mesh, 0.0)
        self.dt = constant(self.mesh, 1.0)
        self.store = QuadratureStore(self.mesh, self.quadrature_degree)
        self.dx = ufl.Measure("dx", domain=self.mesh, subdomain_data=tagged.cell_tags,
                              metadata={"quadrature_degree": self.quadrature_degree})
        self.ds = ufl.Measure("ds", domain=self.mesh, subdomain_data=tagged.facet_tags,
                              metadata={"quadrature_degree": self.quadrature_degree})

        if formulation == "mixed" and self.kinematics.needs_out_of_plane_unknown:
            raise ValueError("plane_stress with formulation 'mixed' (u-p) is not supported, nor needed: in plane "
                             "stress the free thickness change F33 takes up the incompressibility, so the "
                             "displacement formulation does not lock; use formulation='displacement'")
        # Plane stress without a closed-form H33: H33 joins the unknowns (see the module docstring).
        self.out_of_plane_is_unknown = (self.kinematics.needs_out_of_plane_unknown
                                        and not hasattr(law, "plane_stress_out_of_plane"))

        if formulation == "mixed":
            if not hasattr(law, "isochoric_energy"):
                raise ValueError(f"the mixed formulation needs a law with an isochoric/volumetric split; "
                                 f"{type(law).__name__} has none")
            if degree < 2:
                raise ValueError("the mixed formulation is Taylor-Hood: degree must be at least 2")
            (self.displacement_ufl, self.pressure_ufl), (self.test_displacement, self.test_pressure) = \
                self._displacement_and(("Lagrange", degree - 1, ()))
        elif self.out_of_plane_is_unknown:
            if degree < 1:
                raise ValueError(f"degree must be at least 1, got {degree!r}")
            (self.displacement_ufl, self.out_of_plane_ufl), (self.test_displacement, self.test_out_of_plane) = \
                self._displacement_and(("DG", degree - 1, ()))
        else:
            self.space = _compat.vector_space(self.mesh, degree)
            self.unknown = dolfinx.fem.Function(self.space, name="displacement_mm")
            self.test = ufl.TestFunction(self.space)
            self.displacement_ufl, self.test_displacement = self.unknown, self.test
            self.displacement_space = self.space
        self.state = law.bind(self.store, self.dt) if hasattr(law, "bind") else None
        self.bcs: list = []
        self._external_work_terms = []
        self._extra_residual_terms = []
        self._interface_terms = []

    def _displacement_and(self, field):
        """Mixed space [P``degree`` displacement, ``field``]; returns the split unknown and test function."""
        self.space = _compat.mixed_space(self.mesh, [("Lagrange", self.degree, (2,)), field])
        self.unknown = dolfinx.fem.Function(self.space, name="state")
        self.test = ufl.TestFunction(self.space)
        self.displacement_space = self.space.sub(0)
        return ufl.split(self.unknown), ufl.split(self.test)

    # -- kinematics of the unknown ---------------------------------------------------------------------------
    def gradient(self, u, out_of_plane=None):
        """3x3 gradient of the 2-D field ``u``. In plane stress with H33 unknown, the displacement and the test
        function take their own H33 (unknown, test) unless ``out_of_plane`` is given; other fields need it."""
        kin = self.kinematics
        if not kin.needs_out_of_plane_unknown:
            return kin.grad(u)
        if not self.out_of_plane_is_unknown:
            in_plane = ufl.grad(u)
            return kin.grad(u, out_of_plane=self.law.plane_stress_out_of_plane(in_plane[0, 0] + in_plane[1, 1]))
        if out_of_plane is None:
            if u is self.displacement_ufl:
                out_of_plane = self.out_of_plane_ufl
            elif u is self.test_displacement:
                out_of_plane = self.test_out_of_plane
            else:
                raise ValueError("plane stress with H33 as an unknown: gradient() of a field other than the "
                                 "problem's displacement or test function needs out_of_plane= (its H33)")
        return kin.grad(u, out_of_plane=out_of_plane)

    @property
    def dofs(self) -> int:
        """Degrees of freedom of the unknown, over all ranks."""
        return global_dof_count(self.space)

    @property
    def H(self):
        return self.gradient(self.displacement_ufl)

    def stress(self):
        """P (finite strain) or sigma (small strain) of the current iterate."""
        if self.state is not None:
            return self.state.stress(self.H)
        return self.law.stress(self.H)

    # -- loads and constraints ---------------------------------------------------------------------------------
    def fix(self, group: str, component: int, value=0.0):
        """u[component] = value (mm; a float or a fem.Constant that the caller changes in time) on ``group``."""
        bc = fix_component(self.displacement_space, self.tagged, group, component, value)
        self.bcs.append(bc)
        return bc

    def prescribe(self, group: str, component: int):
        """u[component] = g on ``group``; returns the Function g (on the component's space) to set in time."""
        bc, values = prescribe_component(self.displacement_space, self.tagged, group, component)
        self.bcs.append(bc)
        return values

    def add_traction(self, group: str, traction_MPa):
        """Dead-load traction (a UFL 2-vector in MPa, e.g. built on fem.Constants) on facet group ``group``."""
        term = ufl.dot(traction_MPa, self.test_displacement) * self.kinematics.weight * \
            self.ds(self.tagged.facet_tag(group))
        self._external_work_terms.append(term)

    def add_body_force(self, force_density_N_mm3):
        """Dead body force per unit reference volume (a UFL 2-vector, N/mm^3)."""
        self._external_work_terms.append(ufl.dot(force_density_N_mm3, self.test_displacement) *
                                         self.kinematics.weight * self.dx)

    def add_residual_term(self, term):
        """A further residual term linear in ``self.test`` (contact tractions, penalties): added as is, so its
        sign is that of internal virtual work (a force on the body enters with a minus sign)."""
        self._extra_residual_terms.append(term)

    def add_interface_term(self, term):
        """A further internal virtual work term on facets, linear in ``self.test`` (a cohesive law on a crack
        path): part of :meth:`residual_internal_only`, so the energy ledger books its work with the stress power,
        as stored plus dissipated energy of the body."""
        self._interface_terms.append(term)

    # -- forms ------------------------------------------------------------------------------------------------
    def residual_boundary_terms(self):
        """residual() - residual_internal_only(): the contact/penalty and external-load terms alone (or None)."""
        form = None
        for term in self._extra_residual_terms:
            form = term if form is None else form + term
        for term in self._external_work_terms:
            form = -term if form is None else form - term
        return form

    def residual(self):
        form = self.residual_internal_only()
        for term in self._extra_residual_terms:
            form = form + term
        for term in self._external_work_terms:
            form = form - term
        return form

    def _mixed_energy(self):
        J, I1b, I2b = deviatoric_invariants(self.H)
        p = self.pressure_ufl
        return self.law.isochoric_energy(I1b, I2b) + p * (J - 1.0) - p * p / (2.0 * self.law.bulk_modulus_symbol_MPa(J))

    # -- outputs ------------------------------------------------------------------------------------------------
    def displacement_function(self):
        """u (mm) as a Function of its own space: the unknown itself, or a copy of its first part (mixed u-p, or
        plane stress's thickness strain)."""
        return self.unknown if self.displacement_space is self.space else self.unknown.sub(0).collapse()

    def reaction_force_N(self, group: str, component: int) -> float:
        """Force (N) the constraint on ``group`` exerts on the body in direction ``component``: the internal
        virtual work against a field that is 1 on the group's dofs of that component and 0 elsewhere."""
        if not hasattr(self, "_reaction_forms"):
            self._reaction_forms = {}
        key = (group, component)
        if key not in self._reaction_forms:
            self._reaction_forms[key] = compile_form(self.reaction_functional(group, component), label="reaction")
        local = dolfinx.fem.assemble_scalar(self._reaction_forms[key])
        return self.mesh.comm.allreduce(local, op=MPI.SUM)

    def reaction_functional(self, group: str, component: int):
        """The UFL form behind :meth:`reaction_force_N` (for its derivatives)."""
        if not hasattr(self, "_reaction_functionals"):
            self._reaction_functionals = {}
        key = (group, component)
        if key not in self._reaction_functionals:
            indicator = dolfinx.fem.Function(self.space)
            if self.displacement_space is not self.space:  # u-p or plane-stress [u, H33]: u is sub(0)
                sub, _ = self.space.sub(0).sub(component).collapse()
                dofs = dolfinx.fem.locate_dofs_topological(
                    (self.space.sub(0).sub(component), sub), self.mesh.topology.dim - 1, self.tagged.facets(group))[0]
            else:
                dofs = dolfinx.fem.locate_dofs_topological(self.space.sub(component), self.mesh.topology.dim - 1,
                                                           self.tagged.facets(group))
            indicator.x.array[dofs] = 1.0
            self._reaction_functionals[key] = ufl.replace(self.residual_internal_only(), {self.test: indicator})
        return self._reaction_functionals[key]

    def residual_internal_only(self):
        w = self.kinematics.weight
        if self.formulation == "mixed":
            form = ufl.derivative(self._mixed_energy() * w * self.dx, self.unknown, self.test)
        else:
            # With H33 unknown the test gradient carries dh33 at (3, 3): this one integral also holds int P33 dh33.
            form = ufl.inner(self.stress(), self.gradient(self.test_displacement)) * w * self.dx
        for term in self._interface_terms:
            form = form + term
        return form

    def integrate(self, integrand) -> float:
        """Integral over the 3-D body (weighted by the mode's measure) with the problem's quadrature degree."""
        form = compile_form(integrand * self.kinematics.weight * self.dx, label="functional")
        return self.mesh.comm.allreduce(dolfinx.fem.assemble_scalar(form), op=MPI.SUM)

    def out_of_plane_gradient(self) -> dolfinx.fem.Function:
        """H33 = F33 - 1 (a copy, on its DG space) in plane stress with H33 unknown: F33 is the thickness
        stretch, so the current thickness is (1 + H33) thickness_mm."""
        if not self.out_of_plane_is_unknown:
            raise ValueError(f"out_of_plane_gradient: H33 is an unknown only in plane stress with a law without "
                             f"plane_stress_out_of_plane; here mode is {self.kinematics.mode!r} and the law "
                             f"{type(self.law).__name__}")
        return self.unknown.sub(1).collapse()

    def von_mises_per_cell_kPa(self) -> np.ndarray:
        """Cell averages (this rank's owned cells) of the von Mises stress of the Cauchy stress, from the law's
        quadrature points (a viscous law's internal variables live there, so the stress exists nowhere else)."""
        stress = self.stress()
        if getattr(self.law, "finite_strain", True):
            F = ufl.Identity(3) + self.H
            stress = stress * F.T / ufl.det(F)
        deviator = ufl.dev(stress)
        if not hasattr(self, "_von_mises_probe"):
            self._von_mises_field = self.store.field("von_mises_MPa")
            self._von_mises_probe = self.store.compile(ufl.sqrt(1.5 * ufl.inner(deviator, deviator)))
        values = self.store.evaluate(self._von_mises_probe, self._von_mises_field)
        index_map = self.mesh.topology.index_map(self.mesh.topology.dim)
        per_cell = values.reshape(index_map.size_local + index_map.num_ghosts, -1).mean(axis=1)
        return 1e3 * per_cell[:index_map.size_local]  # MPa (N/mm^2) to kPa

    def minimum_jacobian(self) -> float:
        """Smallest det F over all quadrature points (finite strain): <= 0 means an inverted element."""
        if not hasattr(self, "_jacobian_probe"):
            self._jacobian_field = self.store.field("detF", ())
            self._jacobian_probe = self.store.compile(ufl.det(ufl.Identity(3) + self.H))
        values = self.store.evaluate(self._jacobian_probe, self._jacobian_field)
        local = float(values.min()) if values.size else np.inf
        return self.mesh.comm.allreduce(local, op=MPI.MIN)
