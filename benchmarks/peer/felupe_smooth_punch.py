"""The smooth punch in FElupe, for benchmarks/peer.py: run by the peer's own venv (never liverfx's).

    PEER_PYTHON felupe_smooth_punch.py MESH.npz SETUP.json OUT.json

MESH.npz: ``points`` (n x 2, mm: r, z) and ``cells`` (3-node triangles) of liverfx's mesh; midpoints are added
here, so the element is liverfx's P2 triangle (FElupe's QuadraticTriangle, its default quadrature). SETUP.json:
the Mooney-Rivlin 5 coefficients and the bulk modulus (MPa), the cylinder height, the punch width and the
depths of the increments (mm). The law is liverfx's: W = sum C_ij (I1b - 3)^i (I2b - 3)^j + k/4 (J^2 - 1 - 2 ln J).
Boundary conditions: base fixed, u_r = 0 on the axis, u_z = -d exp(-(r/w)^2) on the top face, u_r free there.
Writes the axial force on the top face (N, the whole body: FElupe integrates 2 pi r), Newton iterations and
wall seconds per increment, the set-up time and the import time; an increment whose Newton iteration (FElupe's,
without a line search) does not converge in 25 iterations ends the run, and its depth is written.
"""

import json
import sys
import time

start = time.perf_counter()
import felupe as fem  # noqa: E402
import numpy as np  # noqa: E402
import tensortrax.math as tm  # noqa: E402

import_s = time.perf_counter() - start
#: FElupe's residual norm over the reaction forces' (plus 1e-3 N): its default, sqrt(machine eps), was not reached
#: on the finer meshes (round-off); 1e-7 is far below the 0.5 % the comparison asks of the force.
NEWTON_TOLERANCE = 1e-7


def mooney_rivlin_5(C, C10, C01, C20, C11, C02, bulk):
    J = tm.sqrt(tm.linalg.det(C))
    I1 = tm.trace(C)
    I2 = (I1 ** 2 - tm.trace(C @ C)) / 2
    a = J ** (-2 / 3) * I1 - 3
    b = J ** (-4 / 3) * I2 - 3
    return (C10 * a + C01 * b + C20 * a * a + C11 * a * b + C02 * b * b
            + bulk / 4 * (J ** 2 - 1 - 2 * tm.log(J)))


def main(mesh_path, setup_path, out_path):
    setup = json.loads(open(setup_path).read())
    data = np.load(mesh_path)
    start = time.perf_counter()
    # FElupe's axisymmetric coordinates are (axial, radial), liverfx's (r, z); FElupe wants counter-clockwise
    # triangles, which dolfinx's cells need not be
    points, cells = data["points"][:, ::-1].copy(), data["cells"].copy()
    a, b, c = (points[cells[:, i]] for i in range(3))
    clockwise = (b - a)[:, 0] * (c - a)[:, 1] - (b - a)[:, 1] * (c - a)[:, 0] < 0
    cells[clockwise] = cells[clockwise][:, ::-1]
    mesh = fem.Mesh(points, cells, "triangle").add_midpoints_edges()
    region = fem.RegionQuadraticTriangle(mesh)
    displacement = fem.FieldAxisymmetric(region, dim=2)
    field = fem.FieldContainer([displacement])
    umat = fem.Hyperelastic(mooney_rivlin_5, **setup["law_MPa"])
    solid = fem.SolidBody(umat, field)
    height, width = setup["height_mm"], setup["width_mm"]
    z, r = mesh.points.T
    on_top = np.isclose(z, height)
    boundaries = {
        "base": fem.Boundary(displacement, fx=0.0),
        "axis": fem.Boundary(displacement, fy=0.0, skip=(1, 0)),
        "top": fem.Boundary(displacement, fx=height, skip=(0, 1)),
    }
    profile = np.exp(-(r[on_top] / width) ** 2)
    dof0, dof1 = fem.dof.partition(field, boundaries)
    setup_s = time.perf_counter() - start
    rows, failed_at_mm = [], None
    for depth in setup["depths_mm"]:
        start = time.perf_counter()
        boundaries["top"].update(-depth * profile)
        ext0 = fem.dof.apply(field, boundaries, dof0)
        try:
            result = fem.newtonraphson(items=[solid], x0=field, dof1=dof1, dof0=dof0, ext0=ext0, verbose=0,
                                       tol=NEWTON_TOLERANCE, maxiter=25)
        except fem.tools._newton.NewtonConvergenceError:
            failed_at_mm = depth
            break
        force = fem.tools.force(field, result.fun, boundaries["top"])
        rows.append({"depth_mm": depth, "force_N": -float(force[0]), "newton_iterations": int(result.iterations),
                     "wall_s": time.perf_counter() - start})
    with open(out_path, "w") as out:
        json.dump({"felupe": fem.__version__, "numpy": np.__version__, "dofs": int(displacement.values.size),
                   "import_s": import_s, "setup_s": setup_s, "rows": rows, "failed_at_mm": failed_at_mm}, out)


if __name__ == "__main__":
    main(*sys.argv[1:4])
