"""Elementary shapes used by the verified problems and as building blocks of the liver geometries.

Coordinates in mm. In axisymmetric use, x is the radius r and y the axial coordinate z.
"""

from __future__ import annotations

import math

from mpi4py import MPI

from liverfx.geometry import groups
from liverfx.geometry.gmsh_model import TaggedMesh, build_with_gmsh


def _check_positive(builder: str, **values: float) -> None:
    for key, value in values.items():
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ValueError(f"{builder}: {key} must be a positive number of mm, got {value!r}")


def quarter_annulus(inner_radius_mm: float, outer_radius_mm: float, mesh_size_mm: float,
                    comm=MPI.COMM_WORLD) -> TaggedMesh:
    """Quarter of a thick-walled cylinder's cross-section, centre at the origin, in the first quadrant.

    Facet groups: ``inner`` and ``outer`` arcs, ``symmetry_x`` (on x = 0, normal x), ``symmetry_y`` (on y = 0).
    """
    _check_positive("quarter_annulus", inner_radius_mm=inner_radius_mm, outer_radius_mm=outer_radius_mm,
                    mesh_size_mm=mesh_size_mm)
    if outer_radius_mm <= inner_radius_mm:
        raise ValueError(f"quarter_annulus: outer_radius_mm {outer_radius_mm} must exceed inner_radius_mm "
                         f"{inner_radius_mm}")
    a, b = float(inner_radius_mm), float(outer_radius_mm)

    def build(gmsh):
        geo = gmsh.model.geo
        centre = geo.addPoint(0, 0, 0, mesh_size_mm)
        p = [geo.addPoint(a, 0, 0, mesh_size_mm), geo.addPoint(b, 0, 0, mesh_size_mm),
             geo.addPoint(0, b, 0, mesh_size_mm), geo.addPoint(0, a, 0, mesh_size_mm)]
        bottom = geo.addLine(p[0], p[1])
        outer = geo.addCircleArc(p[1], centre, p[2])
        left = geo.addLine(p[2], p[3])
        inner = geo.addCircleArc(p[3], centre, p[0])
        surface = geo.addPlaneSurface([geo.addCurveLoop([bottom, outer, left, inner])])
        geo.synchronize()
        gmsh.model.addPhysicalGroup(2, [surface], 1)
        gmsh.model.setPhysicalName(2, 1, groups.TISSUE)
        for tag, (curve, name) in enumerate([(inner, groups.INNER), (outer, groups.OUTER),
                                             (left, groups.SYMMETRY_X), (bottom, groups.SYMMETRY_Y)], start=1):
            gmsh.model.addPhysicalGroup(1, [curve], tag)
            gmsh.model.setPhysicalName(1, tag, name)
        gmsh.model.mesh.generate(2)
        return {"inner_radius_mm": a, "outer_radius_mm": b, "mesh_size_mm": mesh_size_mm}

    return build_with_gmsh("quarter_annulus", build, comm)


def rectangle(x0_mm: float, y0_mm: float, width_mm: float, height_mm: float, mesh_size_mm: float,
              comm=MPI.COMM_WORLD, structured_cells: tuple[int, int] | None = None) -> TaggedMesh:
    """Rectangle [x0, x0 + width] x [y0, y0 + height] with facet groups ``left``, ``right``, ``bottom``, ``top``.

    ``structured_cells=(nx, ny)`` gives a transfinite mesh of nx x ny squares cut into 2 triangles each (the
    121-node, 200-triangle slab of Kobayashi is (10, 10)); otherwise an unstructured mesh of ``mesh_size_mm``.
    """
    _check_positive("rectangle", width_mm=width_mm, height_mm=height_mm, mesh_size_mm=mesh_size_mm)

    def build(gmsh):
        geo = gmsh.model.geo
        x1, y1 = x0_mm + width_mm, y0_mm + height_mm
        p = [geo.addPoint(x0_mm, y0_mm, 0, mesh_size_mm), geo.addPoint(x1, y0_mm, 0, mesh_size_mm),
             geo.addPoint(x1, y1, 0, mesh_size_mm), geo.addPoint(x0_mm, y1, 0, mesh_size_mm)]
        lines = [geo.addLine(p[0], p[1]), geo.addLine(p[1], p[2]), geo.addLine(p[2], p[3]), geo.addLine(p[3], p[0])]
        surface = geo.addPlaneSurface([geo.addCurveLoop(lines)])
        if structured_cells is not None:
            nx, ny = structured_cells
            for line, n in zip(lines, (nx, ny, nx, ny)):
                geo.mesh.setTransfiniteCurve(line, n + 1)
            geo.mesh.setTransfiniteSurface(surface)
        geo.synchronize()
        gmsh.model.addPhysicalGroup(2, [surface], 1)
        gmsh.model.setPhysicalName(2, 1, groups.TISSUE)
        names = (groups.BOTTOM, groups.RIGHT, groups.TOP, groups.LEFT)
        for tag, (line, name) in enumerate(zip(lines, names), start=1):
            gmsh.model.addPhysicalGroup(1, [line], tag)
            gmsh.model.setPhysicalName(1, tag, name)
        gmsh.model.mesh.generate(2)
        return {"width_mm": width_mm, "height_mm": height_mm, "mesh_size_mm": mesh_size_mm}

    return build_with_gmsh("rectangle", build, comm)
