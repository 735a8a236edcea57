"""Small problems with closed-form answers that exercise the whole chain: gmsh mesh -> UFL form -> SNES solve.

- :func:`thick_cylinder`: a thick-walled cylinder under internal pressure against Lame's solution, in plane
  strain (a quarter cross-section with symmetry conditions) and in axisymmetry (an (r, z) strip with u_z = 0 on
  both ends, so eps_zz = 0 and the plane-strain solution holds).
- :func:`patch_test`: an affine displacement imposed on the whole boundary of an unstructured mesh must be
  reproduced to round-off inside, in both modes.
- :func:`plane_crack_penetration`: frictionless steady penetration of a wedge into the plane crack half slab
  costs J x thickness per unit advance.
- :func:`needle_size_penetration_slope`: with shaft friction, the penetration force slope of the same half slab
  grows with the needle's width (the trend of Okamura 2004, Table II).

The two plane crack problems are scenarios (:data:`PLANE_CRACK` and each one's changes), built and evaluated by
``liverfx.prepare`` as ``liverfx run`` builds any scenario.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass

import dolfinx.fem
import numpy as np
import ufl
from mpi4py import MPI

import liverfx
from liverfx import _compat
from liverfx.boundary import fix_component, prescribe_function
from liverfx.forms import compile_form
from liverfx.fracture import J_M2_TO_N_MM
from liverfx.geometry import groups, quarter_annulus, rectangle
from liverfx.kinematics import Kinematics
from liverfx.materials.hyperelastic import PA_TO_MPA, LinearElastic
from liverfx.problem import global_dof_count
from liverfx.scenario import Scenario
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
        fixed = [(groups.SYMMETRY_X, 0), (groups.SYMMETRY_Y, 1)]
        loaded = groups.INNER
    elif mode == "axisymmetric":
        tagged = rectangle(a, 0.0, b - a, height_mm, mesh_size_mm, comm=comm)
        fixed = [(groups.BOTTOM, 1), (groups.TOP, 1)]
        loaded = groups.LEFT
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
    dofs = global_dof_count(V)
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
    bcs = [prescribe_function(V, tagged, [groups.LEFT, groups.RIGHT, groups.BOTTOM, groups.TOP], imposed)]
    u, v = dolfinx.fem.Function(V), ufl.TestFunction(V)
    residual = ufl.inner(material.stress(kinematics.grad(u)), kinematics.grad(v)) * kinematics.weight * ufl.dx
    solver = SNESSolver(residual, u, bcs, quadrature_degree=2 * degree + 1)
    solver.solve(label=f"patch_test {mode}")
    solver.destroy()
    local = np.max(np.abs(u.x.array - imposed.x.array)) if u.x.array.size else 0.0
    return comm.allreduce(local, op=MPI.MAX)


#: The half slab of the plane crack problems: x in [0, 10] mm, its symmetry line x = 0 the crack path, the rear
#: fixed; the height, the refinement, the needle and the loading are each problem's.
PLANE_CRACK = {
    "geometry": {"kind": "plane_slab", "mode": "plane_strain", "width_mm": 20.0, "thickness_mm": 20.0, "half": True,
                 "mesh_size_mm": 2.0},
    "material": {"model": "neo_hookean", "shear_modulus_Pa": 20000.0, "bulk_modulus_Pa": 2.0e6},
    "fracture": {"toughness_J_m2": 110.0},
    "solver": {"max_cutbacks": 8, "snes": {"snes_linesearch_type": "bt"}, "contact": {"penalty_scale": 1000.0}},
}


def _merged(base: dict, changes: dict) -> dict:
    """``base`` with ``changes``: tables merged key by key, other values replaced."""
    merged = dict(base)
    for key, value in changes.items():
        merged[key] = _merged(base[key], value) if isinstance(base.get(key), dict) else value
    return merged


def _plane_crack_insertion(what: str, changes: dict, depth_mm: float, steps: int, comm):
    """Prepare :data:`PLANE_CRACK` with ``changes`` (the needle pushed ``depth_mm`` at 1 mm/s in ``steps`` steps)
    and evaluate it. Returns (model, rows, depth, force, index of the first row with a released node, wall time
    of the evaluation) and raises if the crack never opened."""
    loading = {"time_s": [0.0, depth_mm], "value": [0.0, depth_mm], "steps": steps}
    model = liverfx.prepare(Scenario.from_dict(_merged(PLANE_CRACK, {**changes, "loading": loading}), source=what),
                            comm=comm)
    # The shaft friction's regularisation slip is 1e-3 of the smallest cell: mesh-relative, so it is known only
    # once the mesh is (the penetration slope moves by a few % with it: benchmarks/results/needle-trend-2026-12-14.txt).
    slip_mm = 1e-3 * model.prepared.driver.insertion.cell_size_mm
    start = time.perf_counter()
    rows = model.evaluate({"solver.contact.friction_slip_mm": slip_mm}).rows
    wall = time.perf_counter() - start
    force = np.array([r["force_N"] for r in rows])
    depth = np.array([r["depth_mm"] for r in rows])
    released = np.array([r["released_nodes"] for r in rows])
    if not released.any():
        raise RuntimeError(f"{what}: no rupture within {depth_mm} mm")
    return model, rows, depth, force, int(np.argmax(released > 0)), wall


def plane_crack_penetration(size_mm: float, *, depth_mm: float = 12.0, steps: int = 48, increment_mm: float = 1.0,
                            tip_radius_mm: float = 0.0, penalty_smoothing_mm: float = 0.0,
                            comm=MPI.COMM_WORLD) -> dict:
    """A 2 mm Gokgol needle (a 12 degree wedge) pushed ``depth_mm`` into the plane crack half slab (20 x 16 mm,
    20 mm thick, plane strain, neo-Hookean 20 kPa, frictionless, J = 110 J/m^2) along its symmetry line, refined to
    ``size_mm``. Frictionless and elastic, a steady penetration must cost J x thickness per unit advance, so the
    mean penetration force is a closed-form check; the peak and the mean are the mesh-convergence figures."""
    model, rows, depth, force, first, wall = _plane_crack_insertion(f"plane_crack_penetration: h = {size_mm} mm", {
        "geometry": {"height_mm": 16.0, "refine_size_mm": size_mm, "refine_depth_mm": 14.0},
        "tool": {"kind": "needle", "diameter_mm": 2.0, "tip_angle_deg": 12.0, "tip_radius_mm": tip_radius_mm},
        "fracture": {"increment_mm": increment_mm},
        "solver": {"contact": {"penalty_smoothing_mm": penalty_smoothing_mm}}}, depth_mm, steps, comm)
    s = model.scenario
    steady = depth >= depth[first] + 2.0
    return {"size_mm": size_mm,
            "dofs": model.prepared.dofs,
            "peak_force_N": float(force[:first].max()), "rupture_depth_mm": float(depth[first - 1]),
            "mean_penetration_force_N": float(force[steady].mean()),
            "fracture_force_N": s.fracture.toughness_J_m2 * J_M2_TO_N_MM * s.geometry.thickness_mm,
            "energy_balance_max_rel_error": float(max(r["energy_balance_rel_error"] for r in rows[1:])),
            "crack_length_mm": rows[-1]["crack_length_mm"], "wall_time_s": wall, "rows": len(rows)}


def needle_size_penetration_slope(diameter_mm: float, *, tip_angle_deg: float = 12.0, size_mm: float = 1.0,
                                  height_mm: float = 30.0, depth_mm: float = 20.0, steps: int = 20,
                                  friction_coefficient: float = 0.3, release_substeps: int = 8,
                                  fit_start_after_rupture_mm: float = 2.0, comm=MPI.COMM_WORLD) -> dict:
    """The penetration force slope of a needle of ``diameter_mm``: Okamura et al. (2004, Table II) measured that
    after puncture the force grows linearly with depth, and faster for a wider needle (more shaft friction).

    Set-up: a wedge tip of ``tip_angle_deg`` (the same for every diameter, as Okamura compares diameters at one
    tip type) pushed ``depth_mm`` in ``steps`` steps along the symmetry line of the plane crack half slab (20 mm
    wide, ``height_mm`` tall, refined to ``size_mm``), its side x = 10 mm a roller (the tissue around the needle is
    confined by more tissue), Coulomb friction ``friction_coefficient`` on the released crack faces,
    ``release_substeps`` per release. The slope is the least-squares line through the force from
    ``fit_start_after_rupture_mm`` past the first release to the end.

    Returns the slope (penetration_slope_N_per_mm), the fit (intercept, r^2, rms residual, depths and rows), the
    peak force and rupture depth, the energy balance (every row after the first, and the fitted rows), the
    friction work, the largest tissue penetration into the tool, the crack length, the failed releases, Newton
    iterations, dofs, the rows (depth_mm, force_N, released_nodes) and wall_time_s (meshing included)."""
    start = time.perf_counter()
    for key, value in (("depth_mm", depth_mm), ("height_mm", height_mm)):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ValueError(f"needle_size_penetration_slope: {key} must be a positive number of mm, got {value!r}")
    if depth_mm > height_mm - 2.0:
        raise ValueError(f"needle_size_penetration_slope: depth_mm={depth_mm} must leave at least 2 mm of tissue "
                         f"under the tip (height_mm={height_mm})")
    if not (isinstance(steps, int) and steps >= 2):
        raise ValueError(f"needle_size_penetration_slope: steps must be an integer >= 2, got {steps!r}")
    # MUMPS's set-up dominates the factorisation of these ~2000 dof systems; PETSc's own LU gives the same
    # iterates (checked to the printed digits) about 20 % faster, but only on one rank.
    snes = {"pc_factor_mat_solver_type": "petsc"} if comm.size == 1 else {}
    what = f"needle_size_penetration_slope: {diameter_mm} mm needle"
    model, rows, depth, force, first, _ = _plane_crack_insertion(what, {
        "geometry": {"height_mm": height_mm, "refine_size_mm": size_mm,
                     "refine_depth_mm": min(height_mm - 2.0, depth_mm + 4.0), "side_condition": "roller"},
        "tool": {"kind": "needle", "diameter_mm": diameter_mm, "tip_angle_deg": tip_angle_deg,
                 "friction_coefficient": friction_coefficient},
        # release_ratio_step 0.05 (default 0.01): fewer substeps on the way to rupture
        "fracture": {"increment_mm": 1.0, "release_substeps": release_substeps, "release_ratio_step": 0.05},
        "solver": {"snes": snes}}, depth_mm, steps, comm)
    fitted = depth >= depth[first] + fit_start_after_rupture_mm
    if fitted.sum() < 3:
        raise RuntimeError(f"{what}: only {int(fitted.sum())} rows after rupture ({depth[first]:.2f} mm) + "
                           f"{fit_start_after_rupture_mm} mm; increase depth_mm={depth_mm} or steps={steps}")
    slope, intercept = np.polyfit(depth[fitted], force[fitted], 1)
    residual = force[fitted] - (slope * depth[fitted] + intercept)
    spread = float(np.sum((force[fitted] - force[fitted].mean()) ** 2))
    balance = np.array([r["energy_balance_rel_error"] for r in rows])
    return {"diameter_mm": float(diameter_mm), "tip_angle_deg": float(tip_angle_deg), "size_mm": size_mm,
            "friction_coefficient": friction_coefficient,
            "dofs": model.prepared.dofs,
            "peak_force_N": float(force[:first].max()), "rupture_depth_mm": float(depth[first - 1]),
            "penetration_slope_N_per_mm": float(slope), "penetration_intercept_N": float(intercept),
            "fit_r2": 1.0 - float(np.sum(residual ** 2)) / spread if spread > 0 else 1.0,
            "fit_rms_residual_N": float(np.sqrt(np.mean(residual ** 2))),
            "fit_depths_mm": (float(depth[fitted][0]), float(depth[fitted][-1])), "fit_rows": int(fitted.sum()),
            "energy_balance_max_rel_error": float(balance[1:].max()),
            "energy_balance_fit_max_rel_error": float(balance[fitted].max()),
            "friction_work_Nmm": float(rows[-1]["friction_work_Nmm"]),
            "max_penetration_mm": float(max(r["max_penetration_mm"] for r in rows)),
            "crack_length_mm": float(rows[-1]["crack_length_mm"]),
            "release_failures": list(model.prepared.driver.insertion.release_failures),
            "newton_iterations": int(sum(r["newton_iterations"] for r in rows)),
            "rows": [{"depth_mm": r["depth_mm"], "force_N": r["force_N"], "released_nodes": r["released_nodes"]}
                     for r in rows],
            "wall_time_s": time.perf_counter() - start}
