"""Rigid tools: signed distances against hand-computed and brute-force values, numpy = UFL, parameters."""

import math

import dolfinx.fem
import dolfinx.mesh
import numpy as np
import pytest
import ufl
from mpi4py import MPI
from scipy.spatial import cKDTree

from liverfx import _compat
from liverfx.forms import compile_expression
from liverfx.geometry.tools import (GOKGOL_NEEDLES, NUMPY_OPS, UFL_OPS, ChannelNeedle, FlatPunch, Needle, RoundProbe,
                                    SmoothPunch, make_tool, outline_mm)


def _sdf(tool, x, y, tip_y=0.0):
    gap, nx, ny = tool.signed_distance(np.asarray(x, dtype=float), np.asarray(y, dtype=float), tip_y, NUMPY_OPS)
    return np.broadcast_arrays(gap, nx, ny)


def _outline(tool, top_mm: float, spacing_mm: float = 1e-3) -> np.ndarray:
    """Points spaced ``spacing_mm`` along the tool's right outline, tip (at y = 0) to y = ``top_mm``."""
    r = tool.shaft_radius_mm
    if isinstance(tool, Needle):
        L = tool.tip_length_mm
        t = np.linspace(0.0, 1.0, int(math.hypot(r, L) / spacing_mm) + 1)
        tip = np.column_stack([r * t, L * t])
        start = L
    else:
        angle = np.linspace(-math.pi / 2, 0.0, int(r * math.pi / 2 / spacing_mm) + 1)
        tip = np.column_stack([r * np.cos(angle), r + r * np.sin(angle)])
        start = r
    shaft_y = np.linspace(start, top_mm, int((top_mm - start) / spacing_mm) + 1)
    return np.vstack([tip, np.column_stack([np.full_like(shaft_y, r), shaft_y])])


@pytest.mark.serial
def test_gokgol_needles_and_tip_lengths():
    assert GOKGOL_NEEDLES == {2.0: 12.0, 3.0: 18.0, 4.0: 24.0, 5.0: 30.0}
    for diameter, angle in GOKGOL_NEEDLES.items():
        needle = Needle.gokgol(diameter)
        assert (needle.diameter_mm, needle.tip_angle_deg, needle.shaft_radius_mm) == (diameter, angle, diameter / 2)
        # the angle is the included one: the tip is r / tan(angle / 2) long, about 9.4 mm for all four
        assert needle.tip_length_mm == pytest.approx(diameter / 2 / math.tan(math.radians(angle / 2)), rel=1e-14)
        assert 9.3 < needle.tip_length_mm < 9.6
    assert Needle.gokgol(2).tip_length_mm == pytest.approx(9.5144, abs=1e-4)
    with pytest.raises(ValueError, match=r"Needle.gokgol: diameter_mm must be one of \[2.0, 3.0, 4.0, 5.0\], got 2.5"):
        Needle.gokgol(2.5)
    assert RoundProbe().diameter_mm == 6.0 and RoundProbe().tip_length_mm == 3.0


@pytest.mark.serial
def test_needle_distance_at_hand_computed_points():
    needle = Needle(diameter_mm=2.0, tip_angle_deg=60.0)  # half angle 30 deg: tip length sqrt(3) mm
    s, c, L = 0.5, math.sqrt(3) / 2, math.sqrt(3)
    assert needle.tip_length_mm == pytest.approx(L, rel=1e-14)
    tip_y = 5.0
    cases = [  # (x, y - tip_y) -> gap, normal
        ((0.0, -2.0), 2.0, (0.0, -1.0)),                      # straight below the tip
        ((0.3, -1.0), math.hypot(0.3, 1.0), (0.3 / math.hypot(0.3, 1.0), -1.0 / math.hypot(0.3, 1.0))),  # tip zone
        ((1.0, 0.5), 1.0 * c - 0.5 * s, (c, -s)),             # facing the cone
        ((2.0, L - 0.5), math.hypot(1.0, 0.5), (1.0 / math.hypot(1.0, 0.5), -0.5 / math.hypot(1.0, 0.5))),  # edge
        ((3.5, 10.0), 2.5, (1.0, 0.0)),                       # along the shaft
        ((0.0, 1.0), -1.0 * s, (c, -s)),                      # inside, on the axis, closest to the cone
        ((0.9, 10.0), -0.1, (1.0, 0.0)),                      # inside the shaft, closest to its wall
    ]
    for (x, y), gap, normal in cases:
        g, nx, ny = _sdf(needle, x, y + tip_y, tip_y)
        assert float(g) == pytest.approx(gap, abs=1e-12), (x, y)
        assert (float(nx), float(ny)) == pytest.approx(normal, abs=1e-12), (x, y)
        if x > 0:  # the mirrored point, on the other face of the wedge
            g, nx, ny = _sdf(needle, -x, y + tip_y, tip_y)
            assert (float(g), float(nx), float(ny)) == pytest.approx((gap, -normal[0], normal[1]), abs=1e-12)


@pytest.mark.serial
def test_round_probe_distance_at_hand_computed_points():
    probe = RoundProbe(6.0)
    cases = [
        ((0.0, -1.0), 1.0, (0.0, -1.0)),                      # below the tip
        ((4.0 * math.cos(math.pi / 4), 3.0 - 4.0 * math.sin(math.pi / 4)), 1.0,
         (math.cos(math.pi / 4), -math.sin(math.pi / 4))),    # off the cap at 45 deg
        ((5.0, 10.0), 2.0, (1.0, 0.0)),                       # along the shaft
        ((0.0, 1.0), -1.0, (0.0, -1.0)),                      # inside the cap
        ((2.5, 12.0), -0.5, (1.0, 0.0)),                      # inside the shaft
    ]
    for (x, y), gap, normal in cases:
        g, nx, ny = _sdf(probe, x, y - 2.0, -2.0)
        assert float(g) == pytest.approx(gap, abs=1e-12), (x, y)
        assert (float(nx), float(ny)) == pytest.approx(normal, abs=1e-12), (x, y)


@pytest.mark.serial
@pytest.mark.parametrize("tool", [Needle.gokgol(3.0), Needle(4.0, 90.0), RoundProbe(6.0)])
def test_distance_matches_brute_force_and_normals_are_unit(tool):
    rng = np.random.default_rng(7)
    r = tool.shaft_radius_mm
    x = rng.uniform(0.0, 4 * r, 4000)
    y = rng.uniform(-3 * r, tool.tip_length_mm + 3 * r, 4000)
    gap, nx, ny = _sdf(tool, x, y)
    spacing = 1e-3
    outline = _outline(tool, top_mm=tool.tip_length_mm + 20 * r, spacing_mm=spacing)
    distance, nearest = cKDTree(outline).query(np.column_stack([x, y]))
    # the samples lie on the surface, so they are never closer than it and at most half a spacing farther
    assert np.all(np.abs(gap) <= distance + 1e-12)
    assert np.all(distance - np.abs(gap) <= spacing / 2)
    # inside <=> negative gap, by an independent point-in-shape test
    if isinstance(tool, Needle):
        inside = (x <= r) & (y >= x * tool.tip_length_mm / r)
    else:
        inside = np.where(y >= r, x <= r, np.hypot(x, y - r) <= r)
    clear = distance > 1e-3
    assert np.array_equal((gap < 0)[clear], inside[clear])
    assert np.allclose(np.hypot(nx, ny), 1.0, atol=1e-12)
    # outside, the normal points from the closest surface point to the point
    closest = outline[nearest]
    out = gap > 0.05
    assert np.allclose(closest[out, 0] + gap[out] * nx[out], x[out], atol=spacing)
    assert np.allclose(closest[out, 1] + gap[out] * ny[out], y[out], atol=spacing)
    # moving the tool moves the field
    shifted = _sdf(tool, x, y + 7.5, 7.5)
    assert np.allclose(shifted[0], gap, atol=1e-12) and np.allclose(shifted[2], ny, atol=1e-12)


def test_ufl_signed_distance_equals_numpy_on_a_mesh():
    mesh = dolfinx.mesh.create_rectangle(MPI.COMM_WORLD, [np.array([-4.03, -3.07]), np.array([4.11, 14.9])],
                                         [23, 31])
    tip = dolfinx.fem.Constant(mesh, 0.37)
    x = ufl.SpatialCoordinate(mesh)
    tools = [Needle.gokgol(4.0), RoundProbe(6.0), ChannelNeedle(Needle.gokgol(2.0), 0.25)]
    components = []
    for tool in tools:
        components.extend(tool.signed_distance(x[0], x[1], tip, UFL_OPS))
    smooth = SmoothPunch(radius_mm=2.5)
    components.append(smooth.profile_displacement_mm(x[0], tip, UFL_OPS))
    V = _compat.function_space(mesh, "Lagrange", 1, (len(components),))
    values = dolfinx.fem.Function(V)
    values.interpolate(compile_expression(ufl.as_vector(components), _compat.interpolation_points(V)))
    points = V.tabulate_dof_coordinates()
    expected = []
    for tool in tools:
        expected.extend(np.broadcast_arrays(*tool.signed_distance(points[:, 0], points[:, 1], 0.37, NUMPY_OPS)))
    expected.append(smooth.profile_displacement_mm(points[:, 0], 0.37))
    got = values.x.array.reshape(-1, len(components))
    assert np.allclose(got, np.column_stack(expected), atol=1e-12, rtol=0)
    # the grid reaches every region of both tools: outside and inside
    assert (got[:, 0] < 0).any() and (got[:, 0] > 0).any() and (got[:, 3] < 0).any()


@pytest.mark.parametrize("tool", [Needle.gokgol(2.0), Needle(2.0, 12.0, tip_radius_mm=0.2), RoundProbe(6.0),
                                  ChannelNeedle(Needle.gokgol(2.0), 0.25)],
                         ids=["needle", "rounded needle", "probe", "channel needle"])
def test_the_ufl_normal_is_the_gradient_of_the_ufl_distance_also_on_the_axis(tool):
    """The contact's tangent differentiates the distance while its residual uses the normal: they must agree,
    also at x = 0 where the wall or axis nodes sit (a derivative 0 of max(x, 0) there once made a frictionless
    contact's Jacobian unsymmetric and a release estimate diverge), and inside a pre-cut channel (x < 0), where
    the channel needle's distance goes on from the wall (flat there, it lost n_x across the wall, and released
    wall nodes beside the cone ended release paths in line-search failures)."""
    mesh = dolfinx.mesh.create_rectangle(MPI.COMM_WORLD, [np.array([-4.0, -3.0]), np.array([4.0, 15.0])], [32, 36])
    position = ufl.variable(ufl.SpatialCoordinate(mesh))
    gap, nx, ny = tool.signed_distance(position[0], position[1], 0.5, UFL_OPS)
    gradient = ufl.diff(gap, position)
    V = _compat.function_space(mesh, "Lagrange", 1, (4,))
    values = dolfinx.fem.Function(V)
    values.interpolate(compile_expression(ufl.as_vector([gradient[0], gradient[1], nx, ny]),
                                          _compat.interpolation_points(V)))
    points = V.tabulate_dof_coordinates()
    got = values.x.array.reshape(-1, 4)
    assert np.allclose(got[:, :2], got[:, 2:], atol=1e-9)
    on_axis = np.abs(points[:, 0]) < 1e-12
    assert MPI.COMM_WORLD.allreduce(int(on_axis.sum())) > 0


@pytest.mark.serial
def test_crack_area_per_advance():
    needle = Needle.gokgol(2.0)
    assert needle.crack_area_per_advance_mm2("axisymmetric") == pytest.approx(2.0 * math.pi)
    assert needle.crack_area_per_advance_mm2("plane", thickness_mm=20.0) == 20.0
    assert needle.crack_area_per_advance_mm2("plane", thickness_mm=20.0, half_model=True) == 10.0
    with pytest.raises(ValueError, match="needs thickness_mm"):
        needle.crack_area_per_advance_mm2("plane")
    with pytest.raises(ValueError, match="do not apply to the axisymmetric crack"):
        needle.crack_area_per_advance_mm2("axisymmetric", thickness_mm=20.0)
    with pytest.raises(ValueError, match="mode must be 'axisymmetric' or 'plane', got 'radial'"):
        needle.crack_area_per_advance_mm2("radial")
    with pytest.raises(ValueError, match="thickness_mm must be a number > 0.0 mm, got -1"):
        needle.crack_area_per_advance_mm2("plane", thickness_mm=-1)


@pytest.mark.serial
def test_punch_profiles():
    smooth = SmoothPunch(radius_mm=10.0)
    r = np.array([0.0, 10.0, 20.0])
    assert np.allclose(smooth.profile_displacement_mm(r, 2.0), [-2.0, -2.0 / math.e, -2.0 * math.exp(-4.0)])
    flat = FlatPunch(radius_mm=10.0)
    assert flat.covers(np.array([0.0, 10.0, 10.1])).tolist() == [True, True, False]
    u = flat.profile_displacement_mm(np.array([5.0, 12.0]), 3.0)
    assert u[0] == -3.0 and np.isnan(u[1])
    assert not flat.contact and not smooth.contact and Needle.gokgol(2).contact and RoundProbe().contact


@pytest.mark.serial
def test_make_tool_registry_and_errors():
    assert make_tool("needle", diameter_mm=3.0) == Needle(3.0, 18.0)
    assert make_tool("needle", radius_mm=2.5, tip_angle_deg=20.0) == Needle(5.0, 20.0)
    assert make_tool("round_probe") == RoundProbe(6.0) and make_tool("round_probe", radius_mm=2.0) == RoundProbe(4.0)
    assert make_tool("flat_punch", diameter_mm=20.0) == FlatPunch(10.0)
    assert make_tool("smooth_punch", radius_mm=10.0, diameter_mm=20.0) == SmoothPunch(10.0)
    errors = [
        (dict(kind="punch"), "tool kind must be one of"),
        (dict(kind="flat_punch"), r"flat_punch: missing parameter\(s\) \['radius_mm'\]"),
        (dict(kind="needle", diameter_mm=2.0, tip_angle_deg=0.0), "Needle: tip_angle_deg must be a number in"),
        (dict(kind="needle", diameter_mm=2.0, tip_angle_deg=180.0), "Needle: tip_angle_deg"),
        (dict(kind="needle", diameter_mm=2.5), "Needle.gokgol: diameter_mm must be one of"),
        (dict(kind="needle"), "needle: needs diameter_mm"),
        (dict(kind="round_probe", diameter_mm=-6.0), "RoundProbe: diameter_mm must be a number > 0.0 mm, got -6.0"),
        (dict(kind="round_probe", radius_mm=3.0, diameter_mm=7.0), "radius_mm=3.0 and diameter_mm=7.0 disagree"),
        (dict(kind="smooth_punch", radius_mm=10.0, depth_mm=2.0), r"unknown parameter\(s\) \['depth_mm'\]"),
        (dict(kind="flat_punch", radius_mm=float("inf")), "FlatPunch: radius_mm must be a number > 0.0 mm, got inf"),
        (dict(kind="needle", diameter_mm=True, tip_angle_deg=12.0), "Needle: diameter_mm must be a number"),
    ]
    for params, message in errors:
        kind = params.pop("kind")
        with pytest.raises(ValueError, match=message):
            make_tool(kind, **params)


def test_rounded_needle_tip_is_the_sharp_core_swept_by_a_disc():
    import numpy as np

    from liverfx.geometry.tools import Needle

    sharp, rounded = Needle(2.0, 12.0), Needle(2.0, 12.0, tip_radius_mm=0.1)
    x = np.array([0.0, 0.0, 1.2, 0.5])
    y = np.array([0.0, -0.3, 20.0, 5.0])
    gap, nx, ny = rounded.signed_distance(x, y, 0.0)
    assert gap[0] == pytest.approx(0.0, abs=1e-12)  # the lowest point stays at tip_y
    assert gap[1] == pytest.approx(0.3)
    assert gap[2] == pytest.approx(0.2)  # the shaft radius stays d / 2
    assert np.allclose(nx ** 2 + ny ** 2, 1.0)
    # Around the tip the normal turns continuously (a sharp tip jumps from the axis to the face).
    angles = np.linspace(-np.pi / 2, 0.0, 50)
    px, py = 0.2 * np.cos(angles), 0.1 + 0.2 * np.sin(angles)
    _, nx, ny = rounded.signed_distance(px, py, 0.0)
    assert np.max(np.hypot(np.diff(nx), np.diff(ny))) < 0.1
    assert sharp.signed_distance(x, y, 0.0)[0][0] == pytest.approx(0.0, abs=1e-6)
    with pytest.raises(ValueError, match="tip_radius_mm"):
        Needle(2.0, 12.0, tip_radius_mm=1.0)


@pytest.mark.parametrize("tool", [Needle(2.0, 12.0), RoundProbe(6.0), ChannelNeedle(Needle(2.0, 12.0), 0.3)],
                         ids=["needle", "probe", "channel needle"])
def test_the_outline_for_a_picture_is_the_tools_zero_distance(tool):
    tip_y = 5.0
    lines = outline_mm(tool, tip_y, (0.0, 2.0 * tool.shaft_radius_mm), 25.0)
    points = np.concatenate(lines)
    gap, _, _ = tool.signed_distance(points[:, 0], points[:, 1], tip_y, NUMPY_OPS)
    spacing = 2.0 * tool.shaft_radius_mm / 600
    assert np.abs(gap).max() < spacing
    assert points[:, 0].max() == pytest.approx(tool.shaft_radius_mm - getattr(tool, "channel_radius_mm", 0.0),
                                               abs=spacing)
    # a 12 degree tip is narrower than the sampling for spacing / tan(6 deg) = 10 spacings above its point
    assert points[:, 1].min() == pytest.approx(tip_y, abs=10 * spacing) and points[:, 1].max() == pytest.approx(25.0)
    with pytest.raises(ValueError, match="an empty box"):
        outline_mm(tool, tip_y, (1.0, 1.0), 25.0)

