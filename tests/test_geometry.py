"""The liver geometries: Kobayashi's slab (coarse, refined, half, with the vena cava) and Gokgol's r-z block."""

import math
from pathlib import Path

import dolfinx.fem
import numpy as np
import pytest
import ufl
from mpi4py import MPI

from liverfx import _compat
from liverfx.forms import compile_form
from liverfx.geometry import (KOBAYASHI_IN_VIVO_VENA_CAVA, Inclusion, axisymmetric_block, kobayashi_in_vivo_slab,
                              plane_slab)


def _integral(tagged, integrand, measure="dx", subdomain=None):
    """Global value of integrand * d(measure)(subdomain) on the tagged mesh."""
    data = {"dx": tagged.cell_tags, "ds": tagged.facet_tags, "dS": tagged.facet_tags}[measure]
    d = ufl.Measure(measure, domain=tagged.mesh, subdomain_data=data)
    form = integrand * (d if subdomain is None else d(subdomain))
    local = dolfinx.fem.assemble_scalar(compile_form(form, quadrature_degree=2, label="geometry test"))
    return tagged.mesh.comm.allreduce(local, op=MPI.SUM)


def _one(tagged):
    return dolfinx.fem.Constant(tagged.mesh, 1.0)


def _all_vertices(tagged) -> np.ndarray:
    """Every vertex of the global mesh (rows x, y), once, on every rank."""
    x = tagged.mesh.geometry.x[:, :2]
    gathered = np.vstack(tagged.mesh.comm.allgather(x))
    return np.unique(np.round(gathered, 10), axis=0)


def _cell_vertices(tagged) -> np.ndarray:
    """(local cells, 3, 2) coordinates of each local triangle's vertices."""
    dofmap = tagged.mesh.geometry.dofmap
    cells = np.asarray(getattr(dofmap, "array", dofmap)).reshape(-1, 3)
    return tagged.mesh.geometry.x[cells][:, :, :2]


def _longest_edges(corners: np.ndarray) -> np.ndarray:
    edges = corners - np.roll(corners, 1, axis=1)
    return np.linalg.norm(edges, axis=2).max(axis=1)


def _path_vertices(tagged, x_path: float) -> np.ndarray:
    """Sorted y of the vertices on the refined tool path."""
    path = tagged.info["refined_path"]
    v = _all_vertices(tagged)
    on = (np.abs(v[:, 0] - x_path) < 1e-9) & (v[:, 1] > path["y_bottom_mm"] - 1e-9)
    return np.sort(v[on, 1])


def _has_vertex(tagged, point) -> bool:
    return bool(np.min(np.linalg.norm(_all_vertices(tagged) - np.asarray(point), axis=1)) < 1e-10)


def test_coarse_slab_is_kobayashis_121_nodes_200_triangles():
    slab = plane_slab(coarse=True)
    assert (slab.info["vertices"], slab.info["cells"]) == (121, 200)
    assert _has_vertex(slab, (0.0, 60.0)) and slab.info["load_point_mm"] == (0.0, 60.0)
    assert set(slab.facet_names) == {"rear", "front", "side"} and set(slab.cell_names) == {"tissue"}
    assert _integral(slab, _one(slab)) == pytest.approx(3600.0, rel=1e-12)
    lengths = {name: _integral(slab, _one(slab), "ds", slab.facet_tag(name)) for name in slab.facet_names}
    assert lengths == pytest.approx({"rear": 60.0, "front": 60.0, "side": 120.0}, rel=1e-12)
    # alternating diagonals: the mesh is its own mirror image about the needle line x = 0
    owned = slab.mesh.topology.index_map(2).size_local
    centroids = np.vstack(slab.mesh.comm.allgather(_cell_vertices(slab)[:owned].mean(axis=1)))
    assert len(centroids) == 200
    centroids = centroids[np.lexsort(centroids.T)]
    mirrored = centroids * [-1.0, 1.0]
    assert np.allclose(mirrored[np.lexsort(mirrored.T)], centroids, atol=1e-10)


def test_coarse_half_slab_and_coarse_in_vivo_vena_cava():
    half = plane_slab(coarse=True, half=True)
    assert (half.info["vertices"], half.info["cells"]) == (66, 100)
    assert _integral(half, _one(half), "ds", half.facet_tag("symmetry")) == pytest.approx(60.0, rel=1e-12)
    assert _integral(half, _one(half)) == pytest.approx(1800.0, rel=1e-12)

    vivo = kobayashi_in_vivo_slab(coarse=True)
    assert (vivo.info["vertices"], vivo.info["cells"]) == (121, 200)
    assert vivo.info["width_mm"] == 70.0 and not vivo.info["inclusion"]["conforming"]
    cells = vivo.mesh.comm.allreduce(
        int(np.sum(vivo.cells("vena_cava") < vivo.mesh.topology.index_map(2).size_local)), op=MPI.SUM)
    assert cells == vivo.info["vena_cava_cells"] > 0
    # the vessel's triangles are exactly those whose centroid lies in the ellipse
    centroids = _cell_vertices(vivo).mean(axis=1)
    marked = np.zeros(len(centroids), dtype=bool)
    marked[vivo.cells("vena_cava")] = True
    assert np.array_equal(marked, KOBAYASHI_IN_VIVO_VENA_CAVA.contains(centroids[:, 0], centroids[:, 1]))
    assert _integral(vivo, _one(vivo)) == pytest.approx(4900.0, rel=1e-12)
    assert _integral(vivo, _one(vivo), "dS", vivo.facet_tag("vena_cava_wall")) > 0


def test_structured_grids_of_any_square_size():
    same = plane_slab(mesh_size_mm=6.0, structured=True)
    assert (same.info["vertices"], same.info["cells"]) == (121, 200)
    grid = plane_slab(60.0, 40.0, 5.0, structured=True, half=True)
    assert (grid.info["vertices"], grid.info["cells"]) == (7 * 9, 2 * 6 * 8)
    assert grid.info["refined_path"]["spacing_mm"] == 5.0 and grid.info["refined_path"]["vertices"] == 9
    ys = _path_vertices(grid, 0.0)
    assert len(ys) == 9 and np.allclose(np.diff(ys), 5.0, atol=1e-12)
    assert _integral(grid, _one(grid)) == pytest.approx(1200.0, rel=1e-12)
    assert _integral(grid, _one(grid), "ds", grid.facet_tag("symmetry")) == pytest.approx(40.0, rel=1e-12)


def test_half_slab_crack_path_is_evenly_spaced_and_refined():
    slab = plane_slab(mesh_size_mm=4.0, refine_size_mm=0.5, refine_depth_mm=10.2, half=True)
    path = slab.info["refined_path"]
    assert (path["spacing_mm"], path["vertices"], path["depth_mm"]) == (0.5, 21, 10.0)  # 10.2 rounds to 20 cells
    ys = _path_vertices(slab, 0.0)
    assert len(ys) == 21 and ys[-1] == pytest.approx(60.0, abs=1e-12)
    assert np.allclose(np.diff(ys), 0.5, rtol=0, atol=1e-9)
    assert set(slab.facet_names) == {"rear", "front", "side", "symmetry"}
    assert _integral(slab, _one(slab)) == pytest.approx(1800.0, rel=1e-12)
    lengths = {name: _integral(slab, _one(slab), "ds", slab.facet_tag(name)) for name in slab.facet_names}
    assert lengths == pytest.approx({"rear": 30.0, "front": 30.0, "side": 60.0, "symmetry": 60.0}, rel=1e-12)
    # fine within the band around the path, coarse far from it
    corners = _cell_vertices(slab)
    centre = corners.mean(axis=1)
    distance = np.hypot(centre[:, 0], np.maximum(0.0, 50.0 - centre[:, 1]) + np.maximum(0.0, centre[:, 1] - 60.0))
    size = _longest_edges(corners)
    near = size[distance < path["band_mm"] * 0.5]
    far = size[distance > path["band_mm"] + (4.0 - 0.5) / 0.3 + 4.0]
    comm = slab.mesh.comm
    assert comm.allreduce(near.max(initial=0.0), op=MPI.MAX) < 1.6 * 0.5
    assert comm.allreduce(len(far), op=MPI.SUM) > 0
    mean_far = comm.allreduce(far.sum(), op=MPI.SUM) / comm.allreduce(len(far), op=MPI.SUM)
    assert mean_far > 0.7 * 4.0


def test_full_slab_refined_tool_path_is_embedded():
    slab = plane_slab(mesh_size_mm=4.0, refine_size_mm=0.5, refine_depth_mm=6.0)
    ys = _path_vertices(slab, 0.0)
    assert len(ys) == 13 and np.allclose(np.diff(ys), 0.5, atol=1e-9)
    assert _has_vertex(slab, (0.0, 60.0))
    assert _integral(slab, _one(slab), "dS", slab.facet_tag("tool_path")) == pytest.approx(6.0, rel=1e-12)
    assert _integral(slab, _one(slab), "ds", slab.facet_tag("front")) == pytest.approx(60.0, rel=1e-12)


def test_in_vivo_slab_has_a_conforming_vena_cava():
    vivo = kobayashi_in_vivo_slab(mesh_size_mm=3.0)
    a, b = KOBAYASHI_IN_VIVO_VENA_CAVA.semi_axes_mm
    assert set(vivo.cell_names) == {"tissue", "vena_cava"}
    assert _integral(vivo, _one(vivo)) == pytest.approx(4900.0, rel=1e-12)
    vena = _integral(vivo, _one(vivo), "dx", vivo.cell_names["vena_cava"])
    assert vena == pytest.approx(math.pi * a * b, rel=0.01)
    h = ((a - b) / (a + b)) ** 2
    perimeter = math.pi * (a + b) * (1 + 3 * h / (10 + math.sqrt(4 - 3 * h)))  # Ramanujan
    wall = _integral(vivo, _one(vivo), "dS", vivo.facet_tag("vena_cava_wall"))
    assert wall == pytest.approx(perimeter, rel=0.01)
    assert _has_vertex(vivo, (0.0, 70.0))
    # a refined path without a depth runs down to one fine cell above the vessel
    refined = kobayashi_in_vivo_slab(mesh_size_mm=4.0, refine_size_mm=1.0, half=True)
    assert refined.info["refined_path"]["y_bottom_mm"] == pytest.approx(36.0, abs=1e-12)
    assert len(_path_vertices(refined, 0.0)) == 35


def test_half_slab_cuts_a_centred_inclusion_and_keeps_an_off_axis_one():
    centred = plane_slab(70.0, 70.0, 3.0, half=True, inclusion=KOBAYASHI_IN_VIVO_VENA_CAVA)
    area = _integral(centred, _one(centred), "dx", centred.cell_names["vena_cava"])
    assert area == pytest.approx(centred.info["inclusion"]["area_mm2"], rel=0.01)
    assert centred.info["inclusion"]["area_mm2"] == pytest.approx(KOBAYASHI_IN_VIVO_VENA_CAVA.area_mm2 / 2)
    assert _integral(centred, _one(centred), "ds", centred.facet_tag("symmetry")) == pytest.approx(70.0, rel=1e-12)
    standing = Inclusion(center_mm=(15.0, 30.0), semi_axes_mm=(5.0, 8.0))  # taller than wide
    off_axis = plane_slab(70.0, 70.0, 2.0, half=True, inclusion=standing)
    area = _integral(off_axis, _one(off_axis), "dx", off_axis.cell_names["vena_cava"])
    assert area == pytest.approx(math.pi * 40.0, rel=0.01)
    x = ufl.SpatialCoordinate(off_axis.mesh)
    centroid_y = _integral(off_axis, x[1], "dx", off_axis.cell_names["vena_cava"]) / area
    extent_y = _integral(off_axis, (x[1] - 30.0) ** 2, "dx", off_axis.cell_names["vena_cava"]) / area
    assert centroid_y == pytest.approx(30.0, abs=0.05)
    assert extent_y == pytest.approx(8.0 ** 2 / 4, rel=0.03)  # second moment b^2/4: the long axis is along y


@pytest.mark.parametrize("channel_radius_mm", [0.0, 0.5])
def test_axisymmetric_block_volume_groups_and_axis_spacing(channel_radius_mm):
    R, H, r0 = 30.0, 40.0, channel_radius_mm
    block = axisymmetric_block(R, H, 4.0, refine_size_mm=0.5, refine_depth_mm=8.0,
                               channel_radius_mm=r0, tool_radius_mm=6.0)
    x = ufl.SpatialCoordinate(block.mesh)
    assert 2 * math.pi * _integral(block, x[0]) == pytest.approx(math.pi * (R ** 2 - r0 ** 2) * H, rel=1e-12)
    assert set(block.facet_names) == {"axis", "base", "outer", "top_inner", "top_outer"}
    lengths = {name: _integral(block, _one(block), "ds", block.facet_tag(name)) for name in block.facet_names}
    assert lengths == pytest.approx({"axis": H, "base": R - r0, "outer": H, "top_inner": 6.0 - r0,
                                     "top_outer": R - 6.0}, rel=1e-12)
    # "top" is the union of both parts, for ds (a tuple of tags) and for facet indices
    assert block.facet_tag("top") == (block.facet_tag("top_inner"), block.facet_tag("top_outer"))
    assert _integral(block, _one(block), "ds", block.facet_tag("top")) == pytest.approx(R - r0, rel=1e-12)
    union = np.union1d(block.facets("top_inner"), block.facets("top_outer"))
    assert np.array_equal(block.facets("top"), union)
    assert np.array_equal(block.facets(("top_inner", "top_outer")), union)
    ys = _path_vertices(block, r0)
    assert len(ys) == 17 and np.allclose(np.diff(ys), 0.5, atol=1e-9)
    assert _has_vertex(block, (r0, H)) and _has_vertex(block, (6.0, H))
    corners = _cell_vertices(block)
    centre = corners.mean(axis=1)
    near_axis = (centre[:, 0] - r0 < 0.5) & (centre[:, 1] > H - 8.0)
    assert block.mesh.comm.allreduce(_longest_edges(corners)[near_axis].max(initial=0.0), op=MPI.MAX) < 0.8


def test_axisymmetric_block_without_tool_has_one_top_group():
    block = axisymmetric_block(20.0, 10.0, 2.0)
    assert set(block.facet_names) == {"axis", "base", "outer", "top"} and block.facet_aliases == {}
    assert isinstance(block.facet_tag("top"), int)
    with pytest.raises(KeyError, match="no facet group 'top_inner'"):
        block.facets("top_inner")
    x = ufl.SpatialCoordinate(block.mesh)
    assert 2 * math.pi * _integral(block, x[0]) == pytest.approx(math.pi * 400.0 * 10.0, rel=1e-12)


@pytest.mark.parametrize("build, message", [
    (lambda: plane_slab(width_mm=-60.0), "plane_slab: width_mm must be a positive number"),
    (lambda: plane_slab(mesh_size_mm=float("nan")), "plane_slab: mesh_size_mm"),
    (lambda: plane_slab(refine_size_mm=5.0), "refine_size_mm 5.0 must not exceed mesh_size_mm 3.0"),
    (lambda: plane_slab(refine_size_mm=0.5, refine_depth_mm=80.0), "refine_depth_mm 80.0 exceeds"),
    (lambda: plane_slab(refine_depth_mm=10.0), "refine_depth_mm=10.0 needs refine_size_mm"),
    (lambda: plane_slab(coarse=True, refine_size_mm=1.0), "coarse=True .* refine_size_mm=1.0"),
    (lambda: plane_slab(half=1), "half must be True or False"),
    (lambda: plane_slab(mesh_size_mm=7.0, structured=True), "width_mm 60.0 to be a multiple of mesh_size_mm 7.0"),
    (lambda: plane_slab(mesh_size_mm=12.0, structured=True), "even number of columns"),
    (lambda: plane_slab(coarse=True, structured=True), "do not also set structured=True"),
    (lambda: plane_slab(structured=True, mesh_size_mm=6.0, refine_size_mm=1.0), "structured=True is a regular grid"),
    (lambda: plane_slab(inclusion=Inclusion((0.0, 55.0), (10.0, 6.0))), "must lie strictly inside the slab"),
    (lambda: plane_slab(half=True, inclusion=Inclusion((3.0, 30.0), (10.0, 6.0))), "crosses x = 0 off-centre"),
    (lambda: plane_slab(refine_size_mm=0.5, refine_depth_mm=30.0, inclusion=Inclusion((0.0, 30.0), (10.0, 6.0))),
     "reaches the refined tool path"),
    (lambda: plane_slab(inclusion=(0.0, 30.0)), "inclusion must be an Inclusion"),
    (lambda: Inclusion((0.0, 30.0), (10.0, 0.0)), r"Inclusion: semi_axes_mm\[1\] must be a positive number"),
    (lambda: Inclusion((0.0,), (10.0, 5.0)), "Inclusion: center_mm must be a pair"),
    (lambda: axisymmetric_block(30.0, 40.0, 3.0, channel_radius_mm=30.0), "channel_radius_mm 30.0 must be smaller"),
    (lambda: axisymmetric_block(30.0, 40.0, 3.0, channel_radius_mm=-1.0), "channel_radius_mm must be a number >= 0"),
    (lambda: axisymmetric_block(30.0, 40.0, 3.0, tool_radius_mm=31.0), "tool_radius_mm 31.0 must lie between"),
    (lambda: axisymmetric_block(30.0, 0.0, 3.0), "axisymmetric_block: height_mm must be a positive number"),
    (lambda: axisymmetric_block(30.0, 40.0, 3.0, inclusion=Inclusion((26.0, 20.0), (5.0, 3.0))),
     "must lie strictly inside the block"),
    (lambda: axisymmetric_block(30.0, 40.0, 3.0, channel_radius_mm=0.3, inclusion=Inclusion((3.0, 20.0), (3.0, 2.0))),
     r"centred on the axis \(x = 0: a spheroid\) or lie in x > r0"),
    (lambda: axisymmetric_block(30.0, 40.0, 3.0, refine_size_mm=0.5, refine_depth_mm=20.0,
                                inclusion=Inclusion((0.0, 20.0), (5.0, 3.0))), "reaches the refined needle path"),
    (lambda: axisymmetric_block(30.0, 40.0, 3.0, channel_radius_mm=0.5, inclusion=Inclusion((0.0, 20.0), (0.4, 3.0))),
     "lies inside the channel"),
])
def test_invalid_geometry_input_names_the_key(build, message):
    with pytest.raises(ValueError, match=message):
        build()


@pytest.mark.serial
def test_a_scenarios_mesh_file_reads_back_as_the_mesh_it_runs_on(tmp_path):
    """``liverfx mesh``'s .msh: Kobayashi's own slab (coarse = true) with its named groups."""
    import gmsh

    from liverfx.drivers.run import write_mesh_file
    from liverfx.scenario import Scenario

    scenario = Scenario.from_toml(Path(__file__).parent.parent / "demos" / "kobayashi_in_vitro_creep.toml")
    scenario = scenario.with_changes({"geometry.coarse": True, "geometry.mesh_size_mm": None,
                                      "geometry.refine_size_mm": None})
    info = write_mesh_file(scenario, tmp_path / "mesh.msh")
    assert info["gmsh_nodes"] == 121
    gmsh.initialize()
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.merge(str(tmp_path / "mesh.msh"))
        names = {gmsh.model.getPhysicalName(d, t) for d, t in gmsh.model.getPhysicalGroups()}
        assert names == {"tissue", "rear", "front", "side"}
        mesh, cell_tags, _ = _compat.model_to_mesh(gmsh.model, MPI.COMM_SELF, 0, 2)
        assert mesh.topology.index_map(2).size_local == 200 and mesh.topology.index_map(0).size_local == 121
    finally:
        gmsh.finalize()


@pytest.mark.parametrize("r0, inclusion", [
    (0.0, Inclusion((0.0, 8.0), (4.0, 2.5))),  # a spheroid on the axis, under the needle path
    (0.3, Inclusion((0.0, 8.0), (4.0, 2.5))),  # the same with the channel through it
    (0.3, Inclusion((7.0, 10.0), (2.0, 3.0))),  # a ring around the axis
])
def test_axisymmetric_inclusion_has_its_revolved_volume_and_groups(r0, inclusion):
    from scipy.integrate import quad

    tagged = axisymmetric_block(15.0, 20.0, 2.0, refine_size_mm=0.5, refine_depth_mm=8.0, channel_radius_mm=r0,
                                inclusion=inclusion)
    assert {"tissue", "vena_cava"} <= set(tagged.cell_names) and "vena_cava_wall" in tagged.facet_names
    (xc, _), (a, b) = inclusion.center_mm, inclusion.semi_axes_mm
    if xc == 0.0:  # the spheroid outside the channel r < r0: int 2 pi r 2 b sqrt(1 - (r/a)^2) dr
        exact = quad(lambda r: 2 * math.pi * r * 2 * b * math.sqrt(1 - (r / a) ** 2), r0, a)[0]
    else:  # Pappus: the ellipse's area times the path of its centre
        exact = 2 * math.pi * xc * math.pi * a * b
    r = ufl.SpatialCoordinate(tagged.mesh)[0]
    volume = _integral(tagged, 2 * math.pi * r, subdomain=tagged.cell_names["vena_cava"])
    # straight-sided cells on the curved wall, 40 per turn: measured 0.50 to 0.54 % below
    assert volume == pytest.approx(exact, rel=1e-2)
    assert volume < exact
    total = _integral(tagged, 2 * math.pi * r)
    assert total == pytest.approx(math.pi * (15.0 ** 2 - r0 ** 2) * 20.0, rel=1e-12)
