"""Gokgol's axisymmetric region around the tool: the meridian half-plane x = r in [r0, R], y = z in [0, H] (mm).

The base y = 0 is fixed, the tool enters the top y = H at the axis and moves in -y. ``channel_radius_mm`` = r0 > 0
cuts a thin channel along the axis: a material point on the axis cannot open into a crack (its hoop stretch r/r0
would be infinite), so the crack path is the channel wall x = r0 instead. Physical groups (cells; facets):

- ``tissue``;
- ``axis`` (x = r0: the symmetry axis when r0 = 0, the channel wall = crack path otherwise), ``base`` (y = 0),
  ``outer`` (x = R), ``top`` (y = H); with ``tool_radius_mm`` = a the top is split at r = a into ``top_inner``
  (r <= a) and ``top_outer``, and ``top`` remains available as an alias of both (``TaggedMesh.facets("top")``,
  ``facet_tag("top")`` gives the tuple of both tags, which ``ds`` accepts).

With ``inclusion`` (an elliptic section in the meridian plane) the cells inside form the group ``vena_cava`` and its
boundary the facets ``vena_cava_wall``: centred on the axis (x = 0) it is a spheroid the needle heads for, off the
axis (entirely in x > r0) a ring around it.

There is always a vertex at (r0, H) and, with a tool radius, at (a, H). With ``refine_size_mm`` the part of the
axis line from y = H down to y = H - refine_depth is divided into equal segments of exactly ``refine_size_mm`` and
the mesh grades from there (and from the tool's edge point (a, H), where a flat punch's stress is singular) to
``mesh_size_mm``.
"""

from __future__ import annotations

from mpi4py import MPI

from liverfx.geometry import _grading, groups
from liverfx.geometry.gmsh_model import TaggedMesh, build_with_gmsh
from liverfx.geometry.slab import INCLUSION_ELEMENTS_PER_TURN, Inclusion, _add_inclusion_disk

BUILDER = "axisymmetric_block"


def axisymmetric_block_model(radius_mm: float, height_mm: float, mesh_size_mm: float,
                             refine_size_mm: float | None = None, refine_depth_mm: float | None = None,
                             channel_radius_mm: float = 0.0, tool_radius_mm: float | None = None,
                             refine_band_mm: float | None = None, inclusion: Inclusion | None = None):
    """(name, build) for :func:`axisymmetric_block` after checking every parameter."""
    radius = _grading.check_number(BUILDER, "radius_mm", radius_mm)
    height = _grading.check_number(BUILDER, "height_mm", height_mm)
    mesh_size = _grading.check_number(BUILDER, "mesh_size_mm", mesh_size_mm)
    r0 = _grading.check_number(BUILDER, "channel_radius_mm", channel_radius_mm, allow_zero=True)
    if r0 >= radius:
        raise ValueError(f"{BUILDER}: channel_radius_mm {r0} must be smaller than radius_mm {radius}")
    tool = None
    if tool_radius_mm is not None:
        tool = _grading.check_number(BUILDER, "tool_radius_mm", tool_radius_mm)
        if not r0 < tool < radius:
            raise ValueError(f"{BUILDER}: tool_radius_mm {tool} must lie between channel_radius_mm {r0} and "
                             f"radius_mm {radius}")
    path = _grading.refinement_plan(BUILDER, mesh_size, refine_size_mm, refine_depth_mm, height, refine_band_mm)
    if inclusion is not None:
        _check_inclusion(inclusion, r0, radius, height, path)
    info = {"radius_mm": radius, "height_mm": height, "mesh_size_mm": mesh_size, "channel_radius_mm": r0,
            "tool_radius_mm": tool, "load_point_mm": (r0, height)}
    if path is not None:
        info["refined_path"] = path.as_info(r0, height)

    def build(gmsh):
        occ = gmsh.model.occ
        corners = [(r0, 0.0), (radius, 0.0), (radius, height)]
        if tool is not None:
            corners.append((tool, height))
        corners.append((r0, height))
        if path is not None and path.depth_mm < height:
            corners.append((r0, height - path.depth_mm))
        points = [occ.addPoint(x, y, 0) for x, y in corners]
        lines = [occ.addLine(points[i], points[(i + 1) % len(points)]) for i in range(len(points))]
        block = occ.addPlaneSurface([occ.addCurveLoop(lines)])
        vessel = []
        if inclusion is not None:
            _, pieces = occ.fragment([(2, block)], [(2, _add_inclusion_disk(occ, inclusion))])
            inside_block = {tag for dim, tag in pieces[0] if dim == 2}
            vessel = sorted(inside_block & {tag for dim, tag in pieces[1] if dim == 2})
            outside = [(2, tag) for dim, tag in occ.getEntities(2) if tag not in inside_block]
            if outside:  # the part of a spheroid on the axis that lies in the channel x < r0
                occ.remove(outside, recursive=True)
        occ.synchronize()

        tol = 1e-6 * max(radius, height)
        facets = {groups.AXIS: [], groups.BASE: [], groups.OUTER: []}
        facets.update({groups.TOP_INNER: [], groups.TOP_OUTER: []} if tool is not None else {groups.TOP: []})
        if inclusion is not None:
            facets[groups.VENA_CAVA_WALL] = []
        crack_curves = []
        for _, curve in gmsh.model.getEntities(1):
            xmin, ymin, xmax, ymax = _grading.curve_box(gmsh, curve)
            if ymax < tol:
                facets[groups.BASE].append(curve)
            elif ymin > height - tol:
                if tool is None:
                    facets[groups.TOP].append(curve)
                else:
                    facets[groups.TOP_INNER if xmax < tool + tol else groups.TOP_OUTER].append(curve)
            elif xmin > radius - tol:
                facets[groups.OUTER].append(curve)
            elif abs(xmin - r0) < tol and abs(xmax - r0) < tol:
                facets[groups.AXIS].append(curve)
                if path is not None and ymin > height - path.depth_mm - tol:
                    crack_curves.append(curve)
            elif inclusion is not None:
                facets[groups.VENA_CAVA_WALL].append(curve)
            else:
                raise RuntimeError(f"curve {curve} (box {xmin}, {ymin}, {xmax}, {ymax}) is on no boundary")
        cells = {groups.TISSUE: [tag for _, tag in gmsh.model.getEntities(2) if tag not in vessel]}
        if inclusion is not None:
            cells[groups.VENA_CAVA] = vessel
        _grading.name_groups(gmsh, 2, cells)
        _grading.name_groups(gmsh, 1, facets)
        if path is not None:
            if len(crack_curves) != 1:
                raise RuntimeError(f"expected one refined axis curve, found {crack_curves}")
            gmsh.model.mesh.setTransfiniteCurve(crack_curves[0], path.segments + 1)
        edge_points = [points[3]] if tool is not None else []
        options = _grading.size_options(mesh_size)
        if inclusion is not None:
            options["Mesh.MeshSizeFromCurvature"] = INCLUSION_ELEMENTS_PER_TURN
        with _grading.mesh_options(gmsh, options):
            _grading.set_size_field(gmsh, mesh_size, path, crack_curves, edge_points if path is not None else [])
            gmsh.model.mesh.generate(2)
        return dict(info)

    return BUILDER, build


def _check_inclusion(inclusion: Inclusion, r0: float, radius: float, height: float, path) -> None:
    if not isinstance(inclusion, Inclusion):
        raise ValueError(f"{BUILDER}: inclusion must be an Inclusion, got {inclusion!r}")
    (xc, yc), (a, b) = inclusion.center_mm, inclusion.semi_axes_mm
    where = f"inclusion (center_mm={inclusion.center_mm}, semi_axes_mm={inclusion.semi_axes_mm})"
    if not (xc + a < radius and yc - b > 0 and yc + b < height):
        raise ValueError(f"{BUILDER}: {where} must lie strictly inside the block r < {radius}, 0 < z < {height} mm")
    if xc != 0.0 and xc - a <= r0:
        raise ValueError(f"{BUILDER}: {where} must be centred on the axis (x = 0: a spheroid) or lie in x > r0 = "
                         f"{r0} mm (a ring)")
    if path is not None and xc == 0.0 and yc + b > height - path.depth_mm:
        raise ValueError(f"{BUILDER}: {where} reaches the refined needle path (z > {height - path.depth_mm} mm); "
                         "reduce refine_depth_mm or move the inclusion")
    if xc == 0.0 and r0 >= a:
        raise ValueError(f"{BUILDER}: {where} lies inside the channel (semi-axis {a} <= r0 = {r0} mm)")


def axisymmetric_block(radius_mm: float, height_mm: float, mesh_size_mm: float,
                       refine_size_mm: float | None = None, refine_depth_mm: float | None = None,
                       channel_radius_mm: float = 0.0, tool_radius_mm: float | None = None,
                       comm=MPI.COMM_WORLD, refine_band_mm: float | None = None,
                       inclusion: Inclusion | None = None, cell_owners=None) -> TaggedMesh:
    """The r-z block (see the module docstring for the groups, the channel and the refined axis).

    ``info`` has the load point (r0, H) and, when refined, ``refined_path`` (x = r0, top and bottom y, spacing
    and vertex count; the depth is rounded to whole segments of ``refine_size_mm``).
    """
    name, build = axisymmetric_block_model(radius_mm, height_mm, mesh_size_mm, refine_size_mm, refine_depth_mm,
                                           channel_radius_mm, tool_radius_mm, refine_band_mm, inclusion)
    mesh = build_with_gmsh(name, build, comm, cell_owners=cell_owners)
    if tool_radius_mm is not None:
        mesh.facet_aliases[groups.TOP] = (groups.TOP_INNER, groups.TOP_OUTER)
    return mesh
