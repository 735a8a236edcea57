"""Kobayashi's liver slab (in vitro 60 x 60 mm, in vivo 70 x 70 mm with the vena cava) as a plane mesh.

Coordinates in mm: x across the slab, y from the fixed rear wall (y = 0) to the front surface (y = H) where the
tool enters at x = 0 and moves in -y. The full slab spans x in [-W/2, W/2]; the half slab (the symmetric needle
model, whose crack runs along x = 0) spans x in [0, W/2].

Physical groups (cells; facets):

- ``tissue`` and, with an inclusion, ``vena_cava``;
- ``rear`` (y = 0), ``front`` (y = H), ``side`` (the outer vertical side or sides), ``symmetry`` (x = 0, half slab
  only), ``vena_cava_wall`` (the inclusion boundary; interior facets, use ``dS``) and ``tool_path`` (the refined
  segment of x = 0 in the full slab; interior facets).

There is always a mesh vertex at the load point (0, H). With ``refine_size_mm`` the part of x = 0 from y = H down
to y = H - refine_depth is divided into equal segments of exactly ``refine_size_mm`` (the crack advances one vertex
at a time there) and the mesh grades from that size to ``mesh_size_mm`` away from it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from mpi4py import MPI

from liverfx.geometry import _grading, groups
from liverfx.geometry.gmsh_model import TaggedMesh, build_with_gmsh
from liverfx.papers import KOBAYASHI_COARSE_DIVISIONS

BUILDER = "plane_slab"

#: Kobayashi's in vitro slab: 60 x 60 mm, 20 mm thick; the coarse mesh has 10 x 10 squares (121 nodes,
#: 200 triangles), so the load point (0, H) is a node.
KOBAYASHI_IN_VITRO = {"width_mm": 60.0, "height_mm": 60.0, "thickness_mm": 20.0}

#: Elements per 2 pi radians of the inclusion's curvature (about 0.4 % area error on a circle).
INCLUSION_ELEMENTS_PER_TURN = 40


@dataclass(frozen=True)
class Inclusion:
    """An elliptic inclusion (a circle when both semi-axes are equal), in mm, axes along x and y."""

    center_mm: tuple[float, float]
    semi_axes_mm: tuple[float, float]

    def __post_init__(self):
        for key, pair, positive in (("center_mm", self.center_mm, False), ("semi_axes_mm", self.semi_axes_mm, True)):
            if not (isinstance(pair, (tuple, list)) and len(pair) == 2):
                raise ValueError(f"Inclusion: {key} must be a pair (x, y) of mm, got {pair!r}")
            values = tuple(_grading.check_number("Inclusion", f"{key}[{i}]", v, positive=positive)
                           for i, v in enumerate(pair))
            object.__setattr__(self, key, values)

    @property
    def area_mm2(self) -> float:
        return math.pi * self.semi_axes_mm[0] * self.semi_axes_mm[1]

    def contains(self, x, y):
        (xc, yc), (a, b) = self.center_mm, self.semi_axes_mm
        return ((np.asarray(x) - xc) / a) ** 2 + ((np.asarray(y) - yc) / b) ** 2 < 1.0


#: The in vivo model's inferior vena cava. Kobayashi et al. (2009) give no position or size: only that it was the
#: virtual target of the insertion (so it lies on the needle line, x = 0), that it collapsed under the needle
#: (Fig. 12), and that only the initial loading was simulated. Chosen here: a flattened ellipse 20 mm wide and
#: 10 mm deep (the size of a pig's inferior vena cava) whose near side is 35 mm below the front surface, well beyond
#: the depths of that initial loading phase (the same ellipse as demos/kobayashi_in_vivo_vena_cava.toml).
KOBAYASHI_IN_VIVO_VENA_CAVA = Inclusion(center_mm=(0.0, 30.0), semi_axes_mm=(10.0, 5.0))
KOBAYASHI_IN_VIVO = {"width_mm": 70.0, "height_mm": 70.0, "thickness_mm": 20.0}


def _inclusion_top_on_axis(inclusion: Inclusion | None) -> float | None:
    """Highest y of the inclusion on the line x = 0, or None when it does not reach that line."""
    if not isinstance(inclusion, Inclusion):
        return None
    (xc, yc), (a, b) = inclusion.center_mm, inclusion.semi_axes_mm
    if abs(xc) >= a:
        return None
    return yc + b * math.sqrt(1 - (xc / a) ** 2)


def _check_inclusion(inclusion: Inclusion, width: float, height: float, half: bool, path) -> None:
    if not isinstance(inclusion, Inclusion):
        raise ValueError(f"{BUILDER}: inclusion must be an Inclusion, got {inclusion!r}")
    (xc, yc), (a, b) = inclusion.center_mm, inclusion.semi_axes_mm
    if not (abs(xc) + a < width / 2 and yc - b > 0 and yc + b < height):
        raise ValueError(f"{BUILDER}: inclusion (center_mm={inclusion.center_mm}, semi_axes_mm="
                         f"{inclusion.semi_axes_mm}) must lie strictly inside the slab [-{width / 2}, {width / 2}] "
                         f"x [0, {height}] mm")
    crosses_axis = abs(xc) < a
    if half and crosses_axis and xc != 0:
        raise ValueError(f"{BUILDER}: with half=True the inclusion must be centred on x = 0 (symmetric) or lie in "
                         f"x > 0; center_mm={inclusion.center_mm} with semi-axis {a} crosses x = 0 off-centre")
    if half and xc < 0 and not crosses_axis:
        raise ValueError(f"{BUILDER}: with half=True the inclusion must lie in x >= 0, got center_mm="
                         f"{inclusion.center_mm}")
    if path is not None and crosses_axis and _inclusion_top_on_axis(inclusion) > height - path.depth_mm:
        raise ValueError(f"{BUILDER}: the inclusion reaches the refined tool path (x = 0, y > "
                         f"{height - path.depth_mm} mm); reduce refine_depth_mm or move the inclusion")


def _add_inclusion_disk(occ, inclusion: Inclusion) -> int:
    (xc, yc), (a, b) = inclusion.center_mm, inclusion.semi_axes_mm
    if a >= b:
        return occ.addDisk(xc, yc, 0, a, b)
    # OCC wants the major axis along x: build it lying down and stand it up
    disk = occ.addDisk(xc, yc, 0, b, a)
    occ.rotate([(2, disk)], xc, yc, 0, 0, 0, 1, math.pi / 2)
    return disk


def _unstructured_build(width, height, mesh_size, path, half, inclusion):
    x0 = 0.0 if half else -width / 2
    x1 = width / 2

    def build(gmsh):
        occ = gmsh.model.occ
        corners = [(x0, 0.0), (x1, 0.0), (x1, height), (0.0, height)]
        if not half:
            corners.append((x0, height))
        elif path is not None and path.depth_mm < height:
            corners.append((0.0, height - path.depth_mm))
        points = [occ.addPoint(x, y, 0) for x, y in corners]
        lines = [occ.addLine(points[i], points[(i + 1) % len(points)]) for i in range(len(points))]
        slab = occ.addPlaneSurface([occ.addCurveLoop(lines)])
        tools = []
        if inclusion is not None:
            tools.append((2, _add_inclusion_disk(occ, inclusion)))
        if path is not None and not half:
            bottom = occ.addPoint(0.0, height - path.depth_mm, 0)
            tools.append((1, occ.addLine(bottom, points[3])))  # fragment embeds it in the slab
        vena = []
        if tools:
            _, pieces = occ.fragment([(2, slab)], tools)
            inside_slab = {tag for dim, tag in pieces[0] if dim == 2}
            if inclusion is not None:
                vena = sorted(inside_slab & {tag for dim, tag in pieces[1] if dim == 2})
            outside = [(2, tag) for dim, tag in occ.getEntities(2) if tag not in inside_slab]
            if outside:  # the half of a centred inclusion that lies in x < 0
                occ.remove(outside, recursive=True)
        occ.synchronize()
        surfaces = [tag for _, tag in gmsh.model.getEntities(2)]
        tissue = [tag for tag in surfaces if tag not in vena]

        tol = 1e-6 * max(width, height)
        facets = {groups.REAR: [], groups.FRONT: [], groups.SIDE: []}
        if half:
            facets[groups.SYMMETRY] = []
        if inclusion is not None:
            facets[groups.VENA_CAVA_WALL] = []
        if path is not None and not half:
            facets[groups.TOOL_PATH] = []
        crack_curves = []
        for _, curve in gmsh.model.getEntities(1):
            xmin, ymin, xmax, ymax = _grading.curve_box(gmsh, curve)
            if ymax < tol:
                facets[groups.REAR].append(curve)
            elif ymin > height - tol:
                facets[groups.FRONT].append(curve)
            elif xmin > x1 - tol or (not half and xmax < x0 + tol):
                facets[groups.SIDE].append(curve)
            elif abs(xmin) < tol and abs(xmax) < tol:
                on_path = path is not None and ymin > height - path.depth_mm - tol
                facets[groups.SYMMETRY if half else groups.TOOL_PATH].append(curve)
                if on_path:
                    crack_curves.append(curve)
            elif inclusion is not None:
                facets[groups.VENA_CAVA_WALL].append(curve)
            else:
                raise RuntimeError(f"curve {curve} (box {xmin}, {ymin}, {xmax}, {ymax}) is on no boundary")

        cell_groups = {groups.TISSUE: tissue}
        if inclusion is not None:
            cell_groups[groups.VENA_CAVA] = vena
        _grading.name_groups(gmsh, 2, cell_groups)
        _grading.name_groups(gmsh, 1, facets)
        if path is not None:
            if len(crack_curves) != 1:
                raise RuntimeError(f"expected one refined tool-path curve, found {crack_curves}")
            gmsh.model.mesh.setTransfiniteCurve(crack_curves[0], path.segments + 1)
        options = _grading.size_options(mesh_size)
        if inclusion is not None:
            # resolve the vessel's curvature (elements per turn), so that its area and wall are right even when
            # the slab's mesh size is comparable to the vessel
            options["Mesh.MeshSizeFromCurvature"] = INCLUSION_ELEMENTS_PER_TURN
        with _grading.mesh_options(gmsh, options):
            _grading.set_size_field(gmsh, mesh_size, path, crack_curves)
            gmsh.model.mesh.generate(2)
        return {}

    return build


def _structured_build(width, height, half, inclusion, divisions: tuple[int, int]):
    """A regular grid of ``divisions`` = (nx, ny) rectangles over the full slab, written node by node as a
    discrete gmsh model (the half slab keeps its right half).

    Each rectangle is cut along one diagonal, alternating like a chessboard so that the mesh is mirror-symmetric
    about x = 0. An inclusion is the set of triangles whose centroid lies inside it (Kobayashi's in vivo model
    keeps the in vitro mesh and changes the stiffness of the vena cava's elements).
    """
    n_x, n = divisions
    first = n_x // 2 if half else 0

    def build(gmsh):
        model = gmsh.model
        xs = -width / 2 + width * np.arange(first, n_x + 1) / n_x
        ys = height * np.arange(n + 1) / n
        nx = len(xs)

        def node(i, j):  # i counts from the first column kept
            return 1 + i + nx * j

        triangles = []
        for j in range(n):
            for i in range(nx - 1):
                a, b, c, d = node(i, j), node(i + 1, j), node(i + 1, j + 1), node(i, j + 1)
                if (i + first + j) % 2 == 0:
                    triangles += [(a, b, c), (a, c, d)]
                else:
                    triangles += [(a, b, d), (b, c, d)]
        triangles = np.array(triangles, dtype=np.int64)
        coords = np.array([(x, y, 0.0) for y in ys for x in xs])
        centroids = coords[triangles - 1].mean(axis=1)
        in_vena = (inclusion.contains(centroids[:, 0], centroids[:, 1]) if inclusion is not None
                   else np.zeros(len(triangles), dtype=bool))
        if inclusion is not None and not in_vena.any():
            raise RuntimeError(f"the inclusion {inclusion} contains no triangle centroid of the structured mesh")

        surfaces = {groups.TISSUE: model.addDiscreteEntity(2)}
        if inclusion is not None:
            surfaces[groups.VENA_CAVA] = model.addDiscreteEntity(2)
        model.mesh.addNodes(2, surfaces[groups.TISSUE], list(range(1, len(coords) + 1)), coords.ravel().tolist())
        next_element = 1
        for name, mask in ((groups.TISSUE, ~in_vena), (groups.VENA_CAVA, in_vena)):
            if name in surfaces:
                cells = triangles[mask]
                tags = list(range(next_element, next_element + len(cells)))
                model.mesh.addElementsByType(surfaces[name], 2, tags, cells.ravel().tolist())
                next_element += len(cells)

        edges = {groups.REAR: [(node(i, 0), node(i + 1, 0)) for i in range(nx - 1)],
                 groups.FRONT: [(node(i, n), node(i + 1, n)) for i in range(nx - 1)],
                 groups.SIDE: [(node(nx - 1, j), node(nx - 1, j + 1)) for j in range(n)]}
        if half:
            edges[groups.SYMMETRY] = [(node(0, j), node(0, j + 1)) for j in range(n)]
        else:
            edges[groups.SIDE] += [(node(0, j), node(0, j + 1)) for j in range(n)]
        if inclusion is not None:
            owner: dict[tuple[int, int], set] = {}
            for triangle, vena in zip(triangles, in_vena):
                for k in range(3):
                    edge = tuple(sorted((int(triangle[k]), int(triangle[(k + 1) % 3]))))
                    owner.setdefault(edge, set()).add(bool(vena))
            edges[groups.VENA_CAVA_WALL] = sorted(edge for edge, kinds in owner.items() if kinds == {True, False})
        curves = {}
        for name, segment_list in edges.items():
            curve = model.addDiscreteEntity(1)
            tags = list(range(next_element, next_element + len(segment_list)))
            model.mesh.addElementsByType(curve, 1, tags, np.array(segment_list).ravel().tolist())
            next_element += len(segment_list)
            curves[name] = [curve]
        _grading.name_groups(gmsh, 2, {name: [tag] for name, tag in surfaces.items()})
        _grading.name_groups(gmsh, 1, curves)
        return {"structured_divisions": (n_x, n), "vena_cava_cells": int(in_vena.sum())}

    return build


def _grid_divisions(width: float, height: float, size: float) -> tuple[int, int]:
    divisions = []
    for key, side in (("width_mm", width), ("height_mm", height)):
        count = round(side / size)
        if count < 1 or abs(count * size - side) > 1e-9 * side:
            raise ValueError(f"{BUILDER}: structured=True needs {key} {side} to be a multiple of mesh_size_mm {size}")
        divisions.append(int(count))
    if divisions[0] % 2:
        raise ValueError(f"{BUILDER}: structured=True needs an even number of columns (width_mm / mesh_size_mm = "
                         f"{divisions[0]}) so that the load point x = 0 is a node")
    return divisions[0], divisions[1]


def plane_slab_model(width_mm: float = 60.0, height_mm: float = 60.0, mesh_size_mm: float = 3.0,
                     refine_size_mm: float | None = None, refine_depth_mm: float | None = None,
                     coarse: bool = False, half: bool = False, inclusion: Inclusion | None = None,
                     refine_band_mm: float | None = None, structured: bool = False):
    """(name, build) for :func:`plane_slab`: the checked parameters and the gmsh callback (``liverfx mesh``
    writes .msh files with it)."""
    width = _grading.check_number(BUILDER, "width_mm", width_mm)
    height = _grading.check_number(BUILDER, "height_mm", height_mm)
    mesh_size = _grading.check_number(BUILDER, "mesh_size_mm", mesh_size_mm)
    for key, flag in (("coarse", coarse), ("half", half), ("structured", structured)):
        if not isinstance(flag, bool):
            raise ValueError(f"{BUILDER}: {key} must be True or False, got {flag!r}")
    if coarse and structured:
        raise ValueError(f"{BUILDER}: coarse=True is the structured 10 x 10 grid; do not also set structured=True")
    info = {"width_mm": width, "height_mm": height, "half": half, "coarse": coarse,
            "structured": coarse or structured, "load_point_mm": (0.0, height)}
    if coarse or structured:
        what = "coarse=True is Kobayashi's fixed 10 x 10 mesh" if coarse else "structured=True is a regular grid"
        for key, value in (("refine_size_mm", refine_size_mm), ("refine_depth_mm", refine_depth_mm),
                           ("refine_band_mm", refine_band_mm)):
            if value is not None:
                raise ValueError(f"{BUILDER}: {what}; {key}={value!r} does not apply")
        path = None
        divisions = ((KOBAYASHI_COARSE_DIVISIONS, KOBAYASHI_COARSE_DIVISIONS) if coarse
                     else _grid_divisions(width, height, mesh_size))
        info["mesh_size_mm"] = width / divisions[0]
    else:
        path = _grading.refinement_plan(BUILDER, mesh_size, refine_size_mm, refine_depth_mm, height,
                                        refine_band_mm)
        top = _inclusion_top_on_axis(inclusion)
        if path is not None and refine_depth_mm is None and top is not None:
            # the default "whole line" stops one fine cell short of an inclusion lying on the tool path
            path = _grading.refinement_plan(BUILDER, mesh_size, refine_size_mm, None,
                                            height - top - path.size_mm, refine_band_mm)
        info["mesh_size_mm"] = mesh_size
    if inclusion is not None:
        _check_inclusion(inclusion, width, height, half, path)
        info["inclusion"] = {"center_mm": inclusion.center_mm, "semi_axes_mm": inclusion.semi_axes_mm,
                             "area_mm2": inclusion.area_mm2 / (2 if half and abs(inclusion.center_mm[0]) <
                                                               inclusion.semi_axes_mm[0] else 1),
                             "conforming": not info["structured"]}
    if path is not None:
        info["refined_path"] = path.as_info(0.0, height)
    elif info["structured"]:  # the grid's x = 0 line is evenly spaced over the whole height
        spacing = height / divisions[1]
        info["refined_path"] = {"x_mm": 0.0, "y_top_mm": height, "y_bottom_mm": 0.0, "depth_mm": height,
                                "spacing_mm": spacing, "vertices": divisions[1] + 1, "band_mm": None}
    if info["structured"]:
        build = _structured_build(width, height, half, inclusion, divisions)
    else:
        build = _unstructured_build(width, height, mesh_size, path, half, inclusion)
    name = "plane_slab_half" if half else "plane_slab"

    def build_with_info(gmsh):
        figures = dict(info)
        figures.update(build(gmsh) or {})
        return figures

    return name, build_with_info


def plane_slab(width_mm: float = 60.0, height_mm: float = 60.0, mesh_size_mm: float = 3.0,
               refine_size_mm: float | None = None, refine_depth_mm: float | None = None, coarse: bool = False,
               half: bool = False, inclusion: Inclusion | None = None, comm=MPI.COMM_WORLD,
               refine_band_mm: float | None = None, structured: bool = False, cell_owners=None) -> TaggedMesh:
    """Kobayashi's slab, W x H mm (see the module docstring for the groups and the refined tool path).

    ``coarse=True`` is the paper's mesh of 10 x 10 squares cut into 2 triangles each (121 nodes, 200 triangles on
    the full slab, whatever ``mesh_size_mm``); ``structured=True`` is the same kind of grid with squares of
    ``mesh_size_mm`` (W and H multiples of it, an even number of columns). On these grids an inclusion marks the
    triangles whose centroid lies in it. ``refine_band_mm`` is the distance from the refined path within which the
    size stays ``refine_size_mm`` (default 4 cells); without ``refine_depth_mm`` the whole line x = 0 is refined,
    down to one fine cell above an inclusion that lies on it.
    ``info`` has the load point, the inclusion's exact area and, when refined, ``refined_path`` (its x, top and
    bottom y, depth, vertex spacing and count; the depth is rounded to whole segments).
    """
    name, build = plane_slab_model(width_mm, height_mm, mesh_size_mm, refine_size_mm, refine_depth_mm, coarse,
                                   half, inclusion, refine_band_mm, structured)
    return build_with_gmsh(name, build, comm, cell_owners=cell_owners)


def kobayashi_in_vivo_slab(mesh_size_mm: float = 3.0, refine_size_mm: float | None = None,
                           refine_depth_mm: float | None = None, coarse: bool = False, half: bool = False,
                           vena_cava: Inclusion | None = KOBAYASHI_IN_VIVO_VENA_CAVA,
                           comm=MPI.COMM_WORLD) -> TaggedMesh:
    """The 70 x 70 mm in vivo slab with the vena cava (``vena_cava=None`` drops it).

    To compare "with and without the vessel" as Kobayashi did, keep the inclusion and give the ``vena_cava`` cells
    the tissue's material in the run without it: both runs then share one mesh.
    """
    return plane_slab(KOBAYASHI_IN_VIVO["width_mm"], KOBAYASHI_IN_VIVO["height_mm"], mesh_size_mm,
                      refine_size_mm, refine_depth_mm, coarse, half, vena_cava, comm)
