"""Shared pieces of the slab and axisymmetric builders: input checks, the refined tool path and gmsh size fields.

The crack of the insertion model advances node by node along the tool path, so the refined part of that path is
meshed with a fixed number of equal segments (a transfinite curve) and the size field only grades the mesh around
it. Everything here runs inside a ``build(gmsh)`` callback, that is on the gmsh rank only.
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass

#: Growth of the element size (mm per mm of distance) outside the fine band: gentle enough that neighbouring
#: triangles differ by less than about a third in size.
SIZE_GRADIENT = 0.3

#: Width of the fine band on either side of the refined path, in units of the fine size, when not given.
DEFAULT_BAND_CELLS = 4


def check_number(builder: str, key: str, value, *, positive: bool = True, allow_zero: bool = False) -> float:
    """``value`` as a float, or a ValueError naming ``builder`` and ``key``."""
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if ok and positive:
        ok = value >= 0 if allow_zero else value > 0
    if not ok:
        need = "a finite number" if not positive else ("a number >= 0" if allow_zero else "a positive number")
        raise ValueError(f"{builder}: {key} must be {need} of mm, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class RefinedPath:
    """The evenly meshed part of the tool path: ``segments`` segments of ``size_mm``, ``depth_mm`` long."""

    size_mm: float
    segments: int
    depth_mm: float
    band_mm: float

    def as_info(self, x_mm: float, top_y_mm: float) -> dict:
        return {"x_mm": x_mm, "y_top_mm": top_y_mm, "y_bottom_mm": top_y_mm - self.depth_mm,
                "depth_mm": self.depth_mm,
                "spacing_mm": self.size_mm, "vertices": self.segments + 1, "band_mm": self.band_mm}


def refinement_plan(builder: str, mesh_size_mm: float, refine_size_mm, refine_depth_mm, path_length_mm: float,
                    refine_band_mm=None) -> RefinedPath | None:
    """Checked refinement parameters, or None without refinement.

    The refined depth is rounded to a whole number of ``refine_size_mm`` segments so that every crack-path vertex
    is exactly ``refine_size_mm`` from the next (the effective depth is reported in the mesh's info).
    """
    if refine_size_mm is None:
        for key, value in (("refine_depth_mm", refine_depth_mm), ("refine_band_mm", refine_band_mm)):
            if value is not None:
                raise ValueError(f"{builder}: {key}={value!r} needs refine_size_mm")
        return None
    size = check_number(builder, "refine_size_mm", refine_size_mm)
    if size > mesh_size_mm:
        raise ValueError(f"{builder}: refine_size_mm {size} must not exceed mesh_size_mm {mesh_size_mm}")
    depth = path_length_mm if refine_depth_mm is None else check_number(builder, "refine_depth_mm", refine_depth_mm)
    if depth > path_length_mm * (1 + 1e-12):
        raise ValueError(f"{builder}: refine_depth_mm {depth} exceeds the length of the tool path, "
                         f"{path_length_mm} mm")
    segments = max(1, round(depth / size))
    if segments * size > path_length_mm * (1 + 1e-12):
        segments = int(math.floor(path_length_mm / size * (1 + 1e-12)))
    if segments < 1:
        raise ValueError(f"{builder}: refine_size_mm {size} is longer than the tool path, {path_length_mm} mm")
    band = DEFAULT_BAND_CELLS * size if refine_band_mm is None else check_number(
        builder, "refine_band_mm", refine_band_mm)
    return RefinedPath(size_mm=size, segments=int(segments), depth_mm=segments * size, band_mm=band)


@contextlib.contextmanager
def mesh_options(gmsh, values: dict[str, float]):
    """Set gmsh options for one build and restore them afterwards: a gmsh session that outlives the build (gmsh
    >= 4.9 reuses one already initialised) must not inherit this builder's size rules."""
    previous = {name: gmsh.option.getNumber(name) for name in values}
    try:
        for name, value in values.items():
            gmsh.option.setNumber(name, value)
        yield
    finally:
        for name, value in previous.items():
            gmsh.option.setNumber(name, value)


def size_options(mesh_size_mm: float) -> dict[str, float]:
    """Sizes from the background field only (not from points, curvature or boundary extension)."""
    return {"Mesh.MeshSizeFromPoints": 0, "Mesh.MeshSizeFromCurvature": 0, "Mesh.MeshSizeExtendFromBoundary": 0,
            "Mesh.MeshSizeMin": 0, "Mesh.MeshSizeMax": mesh_size_mm, "Mesh.Algorithm": 6}


def _distance_sampling(gmsh, field: int, points_per_curve: int) -> None:
    # gmsh 4.11 renamed NumPointsPerCurve to Sampling (4.13 still reads the old name, 4.8 only knows it)
    try:
        gmsh.model.mesh.field.setNumber(field, "Sampling", points_per_curve)
    except Exception:
        gmsh.model.mesh.field.setNumber(field, "NumPointsPerCurve", points_per_curve)


def set_size_field(gmsh, mesh_size_mm: float, path: RefinedPath | None, curves: list[int],
                   points: list[int] = ()) -> None:
    """Background size: ``path.size_mm`` within ``path.band_mm`` of ``curves``/``points``, growing linearly by
    :data:`SIZE_GRADIENT` to ``mesh_size_mm``; a constant ``mesh_size_mm`` without a path."""
    field = gmsh.model.mesh.field
    if path is None:
        constant = field.add("MathEval")
        field.setString(constant, "F", repr(float(mesh_size_mm)))
        field.setAsBackgroundMesh(constant)
        return
    distance = field.add("Distance")
    if curves:
        field.setNumbers(distance, "CurvesList", list(curves))
        # samples at a tenth of the fine size so the distance is exact to well within a fine cell
        _distance_sampling(gmsh, distance, int(min(100000, 10 * path.segments + 10)))
    if points:
        field.setNumbers(distance, "PointsList", list(points))
    threshold = field.add("Threshold")
    field.setNumber(threshold, "InField", distance)
    field.setNumber(threshold, "SizeMin", path.size_mm)
    field.setNumber(threshold, "SizeMax", mesh_size_mm)
    field.setNumber(threshold, "DistMin", path.band_mm)
    field.setNumber(threshold, "DistMax", path.band_mm + (mesh_size_mm - path.size_mm) / SIZE_GRADIENT)
    field.setAsBackgroundMesh(threshold)


def name_groups(gmsh, dim: int, groups: dict[str, list[int]]) -> None:
    """One physical group per name, tags 1, 2, ... in the order given; empty groups are an error."""
    for tag, (name, entities) in enumerate(groups.items(), start=1):
        if not entities:
            raise RuntimeError(f"physical group {name!r} (dim {dim}) has no entities")
        gmsh.model.addPhysicalGroup(dim, list(entities), tag)
        gmsh.model.setPhysicalName(dim, tag, name)


def curve_box(gmsh, tag: int) -> tuple[float, float, float, float]:
    xmin, ymin, _, xmax, ymax, _ = gmsh.model.getBoundingBox(1, tag)
    return xmin, ymin, xmax, ymax
