"""Small problems with closed-form answers that exercise the whole chain: gmsh mesh -> UFL form -> SNES solve.

- :func:`thick_cylinder`: a thick-walled cylinder under internal pressure against Lame's solution, in plane
  strain (a quarter cross-section with symmetry conditions) and in axisymmetry (an (r, z) strip with u_z = 0 on
  both ends, so eps_zz = 0 and the plane-strain solution holds).
- :func:`patch_test`: an affine displacement imposed on the whole boundary of an unstructured mesh must be
  reproduced to round-off inside, in both modes.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass

import dolfinx.fem
import numpy as np
import ufl
from mpi4py import MPI

from liverfx import _compat
from liverfx.boundary import fix_component, prescribe_function
from liverfx.forms import compile_form
from liverfx.geometry import quarter_annulus, rectangle
from liverfx.kinematics import Kinematics
from liverfx.materials.hyperelastic import PA_TO_MPA, LinearElastic
from liverfx.solve.snes import SNESSolver


def lame_radial_displacement_mm(r_mm, inner_radius_mm, outer_radius_mm, pressure_Pa, E_Pa, poisson):
    """Plane-strain radial displacement of a thick cylinder under internal pressure (Lame)."""
    a2, b2 = inner_radius_mm ** 2, outer_radius_mm ** 2
    p = pressure_Pa * PA_TO_MPA
    A = p * a2 / (b2 - a2)
    B = p * a2 * b2 / (b2 - a2)
    return (1.0 + poisson) / (E_Pa * PA_TO_MPA) * ((1.0 - 2.0 * poisson) * A * r_mm + B / r_mm)


@dataclass
class VerificationResult:
    problem: str
    mode: str
    degree: int
    mesh_size_mm: float
    dofs: int
    ranks: int
    relative_l2_error: float
    inner_displacement_mm: float
    inner_displacement_exact_mm: float
    newton_iterations: int
    wall_time_s: float

    def as_dict(self) -> dict:
        return asdict(self)


def _global_integral(form, quadrature_degree, comm):
    return comm.allreduce(dolfinx.fem.assemble_scalar(compile_form(form, quadrature_degree=quadrature_degree,
                                                                   label="functional")), op=MPI.SUM)


def thick_cylinder(mode: str = "plane_strain", *, inner_radius_mm: float = 10.0, outer_radius_mm: float = 20.0,
                   height_mm: float = 5.0, pressure_Pa: float = 500.0, E_Pa: float = 3000.0,
                   poisson: float = 0.3, mesh_size_mm: float = 1.0, degree: int = 2,
                   comm=MPI.COMM_WORLD) -> VerificationResult:
    """Solve Lame's problem with P``degree`` displacements; returns the error against the closed form."""
    start = time.perf_counter()
    a, b = inner_radius_mm, outer_radius_mm
    if mode == "plane_strain":
        tagged = quarter_annulus(a, b, mesh_size_mm, comm=comm)
        fixed = [("symmetry_x", 0), ("symmetry_y", 1)]
        loaded = "inner"
    elif mode == "axisymmetric":
        tagged = rectangle(a, 0.0, b - a, height_mm, mesh_size_mm, comm=comm)
        fixed = [("bottom", 1), ("top", 1)]
        loaded = "left"
    else:
        raise ValueError(f"thick_cylinder: mode {mode!r} must be 'plane_strain' or 'axisymmetric'")
    mesh = tagged.mesh
    kinematics = Kinematics(mesh, mode)
    material = LinearElastic(E_Pa=E_Pa, poisson=poisson)
    V = _compat.vector_space(mesh, degree)
    u, v = dolfinx.fem.Function(V, name="displacement_mm"), ufl.TestFunction(V)
    bcs = [fix_component(V, tagged, group, component) for group, component in fixed]

    n = ufl.FacetNormal(mesh)
    ds = ufl.Measure("ds", domain=mesh, subdomain_data=tagged.facet_tags)
    p = pressure_Pa * PA_TO_MPA
    w = kinematics.weight
    residual = (ufl.inner(material.stress(kinematics.grad(u)), kinematics.grad(v)) * w * ufl.dx
                + p * ufl.dot(n, v) * w * ds(tagged.facet_tag(loaded)))
    # P2 stiffness integrands are of degree 2; the axisymmetric r and u_r/r factors are not polynomial, and
    # degree 4 makes their quadrature error far smaller than the discretisation error measured here.
    solver = SNESSolver(residual, u, bcs, quadrature_degree=2 * degree)
    iterations = solver.solve(label=f"thick_cylinder {mode}")
    solver.destroy()

    x = ufl.SpatialCoordinate(mesh)
    r = ufl.sqrt(x[0] ** 2 + x[1] ** 2) if mode == "plane_strain" else x[0]
    ur = lame_radial_displacement_mm(r, a, b, pressure_Pa, E_Pa, poisson)
    exact = ufl.as_vector([ur * x[0] / r, ur * x[1] / r]) if mode == "plane_strain" else ufl.as_vector([ur, 0.0])
    error = math.sqrt(_global_integral(ufl.inner(u - exact, u - exact) * ufl.dx, 8, comm)
                      / _global_integral(ufl.inner(exact, exact) * ufl.dx, 8, comm))
    inner_length = _global_integral(1.0 * ds(tagged.facet_tag(loaded)), 4, comm)
    inner_ur = _global_integral(ufl.dot(u, -n) * ds(tagged.facet_tag(loaded)), 6, comm) / inner_length
    dofs = V.dofmap.index_map.size_global * V.dofmap.index_map_bs
    return VerificationResult(
        problem="thick_cylinder", mode=mode, degree=degree, mesh_size_mm=mesh_size_mm, dofs=int(dofs),
        ranks=comm.size, relative_l2_error=error, inner_displacement_mm=inner_ur,
        inner_displacement_exact_mm=lame_radial_displacement_mm(a, a, b, pressure_Pa, E_Pa, poisson),
        newton_iterations=iterations, wall_time_s=time.perf_counter() - start)


def patch_test(mode: str = "plane_strain", *, mesh_size_mm: float = 2.0, degree: int = 1,
               comm=MPI.COMM_WORLD) -> float:
    """Largest nodal error (mm) of an affine displacement imposed on the boundary of a 10 x 8 mm patch."""
    tagged = rectangle(1.0, 0.0, 10.0, 8.0, mesh_size_mm, comm=comm)
    mesh = tagged.mesh
    kinematics = Kinematics(mesh, mode)
    material = LinearElastic(E_Pa=5000.0, poisson=0.45)
    V = _compat.vector_space(mesh, degree)
    if mode == "axisymmetric":  # the affine fields admissible in axisymmetry: u_r = c r, u_z = d z (+ shift)
        def affine(x):
            return np.vstack([0.03 * x[0], -0.02 * x[1] + 0.1])
    else:
        def affine(x):
            return np.vstack([0.01 * x[0] + 0.02 * x[1] + 0.1, -0.015 * x[0] + 0.005 * x[1] - 0.2])
    imposed = dolfinx.fem.Function(V)
    imposed.interpolate(affine)
    bcs = [prescribe_function(V, tagged, ["left", "right", "bottom", "top"], imposed)]
    u, v = dolfinx.fem.Function(V), ufl.TestFunction(V)
    residual = ufl.inner(material.stress(kinematics.grad(u)), kinematics.grad(v)) * kinematics.weight * ufl.dx
    solver = SNESSolver(residual, u, bcs, quadrature_degree=2 * degree + 1)
    solver.solve(label=f"patch_test {mode}")
    solver.destroy()
    local = np.max(np.abs(u.x.array - imposed.x.array)) if u.x.array.size else 0.0
    return comm.allreduce(local, op=MPI.MAX)


PLANE_CRACK_THICKNESS_MM, PLANE_CRACK_TOUGHNESS_J_M2 = 20.0, 110.0


def plane_crack_penetration(size_mm: float, *, depth_mm: float = 12.0, steps: int = 48, increment_mm: float = 1.0,
                            tip_radius_mm: float = 0.0, penalty_smoothing_mm: float = 0.0,
                            comm=MPI.COMM_WORLD) -> dict:
    """A 2 mm Gokgol needle (a 12 degree wedge) pushed ``depth_mm`` into a half slab (20 x 16 mm, 20 mm thick,
    plane strain, neo-Hookean 20 kPa, frictionless, J = 110 J/m^2) along its symmetry line, refined to
    ``size_mm``. Frictionless and elastic, a steady penetration must cost J x thickness per unit advance, so the
    mean penetration force is a closed-form check; the peak and the mean are the mesh-convergence figures."""
    from liverfx.drivers.insertion import ContactInsertion, CrackSpec, ToolPath
    from liverfx.geometry.slab import plane_slab
    from liverfx.geometry.tools import Needle
    from liverfx.materials.hyperelastic import NeoHookean

    tagged = plane_slab(20.0, 16.0, mesh_size_mm=2.0, refine_size_mm=size_mm, refine_depth_mm=14.0, half=True,
                        comm=comm)
    law = NeoHookean(shear_modulus_Pa=20000.0, bulk_modulus_Pa=2e6)
    run = ContactInsertion(tagged, mode="plane_strain", law=law,
                           tool=Needle(2.0, 12.0, tip_radius_mm=tip_radius_mm), surface_y_mm=16.0,
                           contact_groups=["front", "symmetry"],
                           fixed=[("rear", 0), ("rear", 1)],
                           crack=CrackSpec("symmetry", PLANE_CRACK_TOUGHNESS_J_M2, PLANE_CRACK_THICKNESS_MM,
                                           increment_mm=increment_mm),
                           symmetry_factor=2.0, thickness_mm=PLANE_CRACK_THICKNESS_MM, penalty_factor=1000.0,
                           penalty_smoothing_mm=penalty_smoothing_mm,
                           solver_options={"snes_linesearch_type": "bt"})
    start = time.perf_counter()
    rows = run.run(ToolPath((0.0, depth_mm), (0.0, depth_mm)), np.linspace(0.0, depth_mm, steps + 1)[1:])
    wall = time.perf_counter() - start
    force = np.array([r["force_N"] for r in rows])
    depth = np.array([r["depth_mm"] for r in rows])
    released = np.array([r["released_nodes"] for r in rows])
    if not released.any():
        raise RuntimeError(f"h = {size_mm} mm: no rupture within {depth_mm} mm")
    first = int(np.argmax(released > 0))
    steady = depth >= depth[first] + 2.0
    return {"size_mm": size_mm,
            "dofs": run.problem.space.dofmap.index_map.size_global * run.problem.space.dofmap.index_map_bs,
            "peak_force_N": float(force[:first].max()), "rupture_depth_mm": float(depth[first - 1]),
            "mean_penetration_force_N": float(force[steady].mean()),
            "fracture_force_N": PLANE_CRACK_TOUGHNESS_J_M2 * 1e-3 * PLANE_CRACK_THICKNESS_MM,
            "energy_balance_max_rel_error": float(max(r["energy_balance_rel_error"] for r in rows[1:])),
            "crack_length_mm": rows[-1]["crack_length_mm"], "wall_time_s": wall, "rows": len(rows)}
