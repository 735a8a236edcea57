"""Rigid analytic tools in the (x, y) half plane: axis x = 0, the tool occupies y >= tip_y and moves in -y.

In axisymmetry x is the radius r (the shapes are bodies of revolution); in the plane slab the same profiles,
mirrored about x = 0 (through |x|), are 2-D tools: the needle becomes a wedge, the probe a round-ended strip.

Two families:

- contact tools, :class:`RoundProbe` and :class:`Needle`, with ``signed_distance(x, y, tip_y, ops)`` ->
  (gap, normal_x, normal_y): gap > 0 outside the tool, < 0 inside (minus the penetration depth), normal the unit
  outward normal of the tool surface at the closest surface point. It is written once against an ``ops``
  namespace and evaluates numpy arrays with :data:`NUMPY_OPS` and UFL expressions (the current position of the
  tissue, tip_y a Constant) with :data:`UFL_OPS`;
- prescribed-displacement tools, :class:`FlatPunch` (the nodes under it are bonded to it) and
  :class:`SmoothPunch` (every top node follows a Gaussian profile in y and slides freely in x).

Both contact tools are convex: inside, the distance to the surface is the smallest distance to the lines of its
faces, so the gap is the largest of the faces' half-plane functions; outside, the closest surface point lies on a
face, at the tip or at the tip-shaft edge, told apart by the projection on the cone generator.
"""

from __future__ import annotations

import math
from dataclasses import MISSING, dataclass, fields
from types import SimpleNamespace

import numpy as np
import ufl

from liverfx.papers import GOKGOL_TIP_ANGLE_DEG

#: Smoothing length (mm) inside square roots: the distance to the tip vertex is sqrt(r^2 + eps^2), so its
#: derivative stays finite when a point sits exactly on the tip (a node at the load point under a needle at rest);
#: the distance changes by at most eps.
SQRT_EPS_MM = 1e-9

NUMPY_OPS = SimpleNamespace(
    name="numpy", sqrt=np.sqrt, abs=np.abs, exp=np.exp, max=np.maximum, min=np.minimum, where=np.where,
    lt=np.less, le=np.less_equal, gt=np.greater, ge=np.greater_equal, and_=np.logical_and)


def _ufl_abs(a):
    # |a| with the derivative +1 at a = 0 (UFL's abs has sign(0) = 0 there): nodes on the symmetry line sit at
    # x = 0 exactly, and a zero derivative there made the contact tangent inconsistent with the residual.
    return ufl.conditional(ufl.ge(a, 0.0), a, -a)


UFL_OPS = SimpleNamespace(
    name="ufl", sqrt=ufl.sqrt, abs=_ufl_abs, exp=ufl.exp, max=ufl.max_value, min=ufl.min_value, where=ufl.conditional,
    lt=ufl.lt, le=ufl.le, gt=ufl.gt, ge=ufl.ge, and_=ufl.And)


def _number(tool: str, key: str, value, low: float = 0.0, high: float | None = None, unit: str = "mm") -> float:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and value > low
    if ok and high is not None:
        ok = value < high
    if not ok:
        span = f"in ({low}, {high})" if high is not None else f"> {low}"
        raise ValueError(f"{tool}: {key} must be a number {span} {unit}, got {value!r}")
    return float(value)


def _mirror_sign(x, ops):
    # +1 on the axis as well, so that normals stay unit length there
    return ops.where(ops.ge(x, 0.0), 1.0, -1.0)


class _ContactTool:
    """Common part of the contact tools: a shaft of diameter ``diameter_mm`` ending in a convex tip."""

    contact = True
    diameter_mm: float

    @property
    def shaft_radius_mm(self) -> float:
        return 0.5 * self.diameter_mm

    @property
    def rounded_tip(self) -> bool:
        """Whether the distance has the rounded tip's form (the form changes with it, its radius does not)."""
        return False

    def crack_area_per_advance_mm2(self, mode: str, thickness_mm: float | None = None,
                                   half_model: bool = False) -> float:
        """Crack area (mm^2) opened per mm of crack advance.

        ``"axisymmetric"``: the needle's circumference pi d (Gokgol: crack area = circumference x crack length).
        ``"plane"``: the slab thickness; the crack is a slit of that depth and the fracture energy is J times the
        slit's area (one crack, not its two faces). ``half_model=True`` (plane only) halves it for a model of one
        half of a symmetric slab, whose strain energy and tool work are half of the whole slab's.
        """
        if mode == "axisymmetric":
            if thickness_mm is not None or half_model:
                raise ValueError(f"{type(self).__name__}: thickness_mm and half_model do not apply to the "
                                 "axisymmetric crack (it is the needle circumference times the length)")
            return math.pi * self.diameter_mm
        if mode == "plane":
            if thickness_mm is None:
                raise ValueError(f"{type(self).__name__}: the plane crack area needs thickness_mm")
            thickness = _number(type(self).__name__, "thickness_mm", thickness_mm)
            return thickness / 2 if half_model else thickness
        raise ValueError(f"{type(self).__name__}: mode must be 'axisymmetric' or 'plane', got {mode!r}")


@dataclass(frozen=True)
class RoundProbe(_ContactTool):
    """Cylinder of ``diameter_mm`` with a hemispherical tip (Gokgol's 6 mm indentation probe)."""

    diameter_mm: float = 6.0
    kind = "round_probe"

    def __post_init__(self):
        object.__setattr__(self, "diameter_mm", _number("RoundProbe", "diameter_mm", self.diameter_mm))

    @property
    def tip_length_mm(self) -> float:
        return self.shaft_radius_mm

    def shape_numbers(self) -> dict[str, float]:
        return {"shaft_radius_mm": self.shaft_radius_mm}

    def signed_distance(self, x, y, tip_y, ops=NUMPY_OPS, numbers=None):
        radius = (numbers or self.shape_numbers())["shaft_radius_mm"]
        X = ops.abs(x)
        below = y - (tip_y + radius)  # height above the centre of the hemisphere (< 0 on the round part)
        rho = ops.sqrt(X * X + below * below + SQRT_EPS_MM ** 2)
        on_cap = ops.lt(below, 0.0)
        gap = ops.where(on_cap, rho - radius, X - radius)
        sign = _mirror_sign(x, ops)
        nx = ops.where(on_cap, X / rho, 1.0) * sign
        ny = ops.where(on_cap, below / rho, 0.0)
        return gap, nx, ny


#: Gokgol et al. (2012): needle diameter (mm) -> entry angle (deg).
GOKGOL_NEEDLES = GOKGOL_TIP_ANGLE_DEG


@dataclass(frozen=True)
class Needle(_ContactTool):
    """Shaft of ``diameter_mm`` with a sharp conical tip (a wedge in the plane) of included angle ``tip_angle_deg``.

    Gokgol et al. (2012) give "entry angles" of 12, 18, 24 and 30 degrees for the 2, 3, 4 and 5 mm needles and a
    drawing (Fig. 4b) that is not in the text; the paper does not say whether the angle is the full or the half
    angle. Taken here as the full (included) angle, the convention for a conical tip (Okamura's "28 deg cone"): the
    half angle is tip_angle/2 and the tips are all about 9.4 mm long (d/2 / tan(angle/2)); as half angles they
    would be 4.3-4.7 mm long and twice as blunt.
    """

    diameter_mm: float
    tip_angle_deg: float
    #: Radius (mm) of a rounded tip: the sharp shape shrunk by it and swept by a disc of it, so the normal turns
    #: smoothly at the tip (Newton's tangent stays consistent there); 0 is the ideal sharp tip.
    tip_radius_mm: float = 0.0
    kind = "needle"

    def __post_init__(self):
        object.__setattr__(self, "diameter_mm", _number("Needle", "diameter_mm", self.diameter_mm))
        object.__setattr__(self, "tip_angle_deg",
                           _number("Needle", "tip_angle_deg", self.tip_angle_deg, 0.0, 180.0, "degrees"))
        rho = self.tip_radius_mm
        if not (isinstance(rho, (int, float)) and math.isfinite(rho) and 0.0 <= rho < 0.5 * self.diameter_mm):
            raise ValueError(f"Needle: tip_radius_mm must be in [0, diameter_mm / 2), got {rho!r}")

    @classmethod
    def gokgol(cls, diameter_mm: float) -> "Needle":
        """One of Gokgol's four needles: 2, 3, 4 or 5 mm with 12, 18, 24 or 30 degree tips."""
        for diameter, angle in GOKGOL_NEEDLES.items():
            if isinstance(diameter_mm, (int, float)) and abs(diameter_mm - diameter) < 1e-9:
                return cls(diameter, angle)
        raise ValueError(f"Needle.gokgol: diameter_mm must be one of {sorted(GOKGOL_NEEDLES)}, got {diameter_mm!r}")

    @property
    def half_angle_rad(self) -> float:
        return math.radians(0.5 * self.tip_angle_deg)

    @property
    def tip_length_mm(self) -> float:
        return self.shaft_radius_mm / math.tan(self.half_angle_rad)

    @property
    def rounded_tip(self) -> bool:
        return self.tip_radius_mm > 0.0

    def shape_numbers(self) -> dict[str, float]:
        """The numbers :meth:`signed_distance` is made of: those of the sharp core (the needle shrunk by the tip
        radius rho) and rho. A contact form holds each in a Constant, so a new size or angle compiles nothing."""
        rho = self.tip_radius_mm
        radius = 0.5 * (self.diameter_mm - 2.0 * rho)
        s, c = math.sin(self.half_angle_rad), math.cos(self.half_angle_rad)
        return {"core_radius_mm": radius, "core_tip_length_mm": radius / math.tan(self.half_angle_rad),
                "core_generator_mm": radius / s, "sin_half_angle": s, "cos_half_angle": c, "tip_radius_mm": rho}

    def signed_distance(self, x, y, tip_y, ops=NUMPY_OPS, numbers=None):
        n = numbers or self.shape_numbers()
        if self.rounded_tip:
            # Offset of a convex shape (the shrunk sharp needle swept by a disc of radius rho): its distance minus
            # rho. The lowest point, rho below the core's tip, is at tip_y; the shaft radius stays d / 2.
            rho = n["tip_radius_mm"]
            gap, nx, ny = _sharp_cone_distance(x, y, tip_y + rho, ops, n)
            return gap - rho, nx, ny
        return _sharp_cone_distance(x, y, tip_y, ops, n)


def _sharp_cone_distance(x, y, tip_y, ops, n):
    """Signed distance and outward normal of the sharp core of :meth:`Needle.shape_numbers` ``n``."""
    radius, length, generator = n["core_radius_mm"], n["core_tip_length_mm"], n["core_generator_mm"]
    s, c = n["sin_half_angle"], n["cos_half_angle"]
    X = ops.abs(x)
    Y = y - tip_y
    cone = X * c - Y * s  # signed distance to the cone face's line, outward normal (c, -s)
    shaft = X - radius
    along = X * s + Y * c  # position along the generator, 0 at the tip, `generator` at the edge
    inside = ops.le(ops.max(cone, shaft), 0.0)
    d_tip = ops.sqrt(X * X + Y * Y + SQRT_EPS_MM ** 2)
    ex, ey = X - radius, Y - length
    d_edge = ops.sqrt(ex * ex + ey * ey + SQRT_EPS_MM ** 2)
    before_tip, before_edge, below_edge = ops.lt(along, 0.0), ops.le(along, generator), ops.lt(Y, length)

    def pick(at_tip, on_cone, at_edge, on_shaft, inside_cone, inside_shaft):
        outside = ops.where(before_tip, at_tip,
                            ops.where(before_edge, on_cone, ops.where(below_edge, at_edge, on_shaft)))
        return ops.where(inside, ops.where(ops.ge(cone, shaft), inside_cone, inside_shaft), outside)

    gap = pick(d_tip, cone, d_edge, shaft, cone, shaft)
    nx = pick(X / d_tip, c, ex / d_edge, 1.0, c, 1.0) * _mirror_sign(x, ops)
    ny = pick(Y / d_tip, -s, ey / d_edge, 0.0, -s, 0.0)
    return gap, nx, ny


@dataclass(frozen=True)
class ChannelNeedle(_ContactTool):
    """A needle in a pre-cut channel of radius r0 (the axisymmetric crack path), placed with its axis on the
    channel wall x = r0 so that its tip touches the tissue from depth 0 as the needle does the real (r0 = 0) tissue.

    Its cone is the needle's cone moved outward by r0: the needle of diameter d - 2 r0 and the same angle (shaft
    radius still R = d / 2 from the block's axis). It is seen from the tissue side only: inside the channel
    (x < r0, i.e. x < 0 relative to the placement) the distance goes on from the wall with the wall's normal
    (:meth:`signed_distance`). Mirroring it across the axis instead, as a plain shifted Needle would, sends a
    released wall node that bulges into the channel towards a phantom cone on the far side, and the Newton solves
    of the crack loop then end in line-search failures (measured: every release path failed beyond 3.5 mm of the
    default demo).

    ``diameter_mm`` is the real needle's (the crack area is pi d per mm of crack, Gokgol)."""

    needle: Needle
    channel_radius_mm: float
    kind = "needle"

    def __post_init__(self):
        if not isinstance(self.needle, Needle):
            raise ValueError(f"ChannelNeedle: needle must be a Needle, got {type(self.needle).__name__}")
        r0 = self.channel_radius_mm
        if not (isinstance(r0, (int, float)) and math.isfinite(r0)
                and 0.0 <= r0 < self.needle.shaft_radius_mm - self.needle.tip_radius_mm):
            raise ValueError(f"ChannelNeedle: channel_radius_mm must be in [0, needle radius - tip radius) = "
                             f"[0, {self.needle.shaft_radius_mm - self.needle.tip_radius_mm:g}), got {r0!r}")

    @property
    def diameter_mm(self) -> float:
        return self.needle.diameter_mm

    @property
    def tip_angle_deg(self) -> float:
        return self.needle.tip_angle_deg

    @property
    def core(self) -> Needle:
        """The shifted cone: the needle shrunk by the channel radius."""
        return Needle(self.needle.diameter_mm - 2.0 * self.channel_radius_mm, self.needle.tip_angle_deg,
                      tip_radius_mm=self.needle.tip_radius_mm)

    @property
    def tip_length_mm(self) -> float:
        return self.core.tip_length_mm

    @property
    def rounded_tip(self) -> bool:
        return self.needle.rounded_tip

    def shape_numbers(self) -> dict[str, float]:
        return self.core.shape_numbers()

    def signed_distance(self, x, y, tip_y, ops=NUMPY_OPS, numbers=None):
        """Distance of points (x relative to the channel wall) to the shifted cone. Inside the channel (x < 0) it
        goes on from the wall to first order, g(0, y) + x n_x(0, y), with the wall's normal: a point in the
        channel beside the cone is that much deeper inside the real needle, which is pushed out towards the
        wall, and the distance's gradient is the normal on both sides of the wall. Taken as g(0, y) (flat in x)
        its gradient lost n_x across the wall, so the contact's tangent was not the residual's there, and the
        released wall nodes beside the cone (on the wall to 1e-4 mm) ended every release path of a refined
        mesh in line-search failures."""
        # where(x >= 0, x, 0), not max(x, 0): UFL's max has the derivative 0 at x = 0, where a wall node sits
        # under the tip.
        inside = ops.lt(x, 0.0)
        gap, nx, ny = self.core.signed_distance(ops.where(inside, 0.0, x), y, tip_y, ops, numbers)
        return ops.where(inside, gap + x * nx, gap), nx, ny


class _Punch:
    """Common part of the prescribed-displacement tools: a radius, no contact, no tip."""

    contact = False
    tip_length_mm = 0.0
    radius_mm: float

    def __post_init__(self):
        object.__setattr__(self, "radius_mm", _number(type(self).__name__, "radius_mm", self.radius_mm))

    @property
    def shaft_radius_mm(self) -> float:
        return self.radius_mm


@dataclass(frozen=True)
class FlatPunch(_Punch):
    """Flat cylindrical punch of ``radius_mm``: the top nodes with r <= radius are bonded to it (no contact)."""

    radius_mm: float
    kind = "flat_punch"

    def covers(self, r_mm, tolerance_mm: float = 1e-9):
        """True where a top-face point at reference radius ``r_mm`` is bonded to the punch."""
        return np.abs(np.asarray(r_mm)) <= self.radius_mm + tolerance_mm

    def profile_displacement_mm(self, r_mm, depth_mm):
        """Axial displacement of the top nodes at reference radius ``r_mm``: -depth where bonded, nan where free
        (a flat punch prescribes nothing there)."""
        return np.where(self.covers(r_mm), -np.asarray(depth_mm, dtype=float), np.nan)


@dataclass(frozen=True)
class SmoothPunch(_Punch):
    """Smooth indenter: every top node follows u_y = -depth exp(-(r/w)^2), w = ``radius_mm``, and slides in r."""

    radius_mm: float
    kind = "smooth_punch"

    def profile_displacement_mm(self, r_mm, depth_mm, ops=NUMPY_OPS):
        """Axial displacement at reference radius ``r_mm`` (numpy arrays, or UFL with ``ops=UFL_OPS``)."""
        ratio = r_mm / self.radius_mm
        return -depth_mm * ops.exp(-ratio * ratio)


TOOL_KINDS = {"flat_punch": FlatPunch, "smooth_punch": SmoothPunch, "round_probe": RoundProbe, "needle": Needle}


def make_tool(kind: str, **params):
    """A tool from its registry name and parameters.

    ``radius_mm`` and ``diameter_mm`` are interchangeable (both may be given if they agree); a needle without
    ``tip_angle_deg`` gets Gokgol's angle for its diameter.
    """
    if kind not in TOOL_KINDS:
        raise ValueError(f"tool kind must be one of {sorted(TOOL_KINDS)}, got {kind!r}")
    cls = TOOL_KINDS[kind]
    accepted = {f.name for f in fields(cls)}
    params = dict(params)
    size_key = "radius_mm" if "radius_mm" in accepted else "diameter_mm"
    other_key, factor = ("diameter_mm", 0.5) if size_key == "radius_mm" else ("radius_mm", 2.0)
    if other_key in params:
        value = params.pop(other_key)
        converted = _number(kind, other_key, value) * factor
        if size_key in params and not math.isclose(_number(kind, size_key, params[size_key]), converted,
                                                   rel_tol=1e-12):
            raise ValueError(f"{kind}: {other_key}={value!r} and {size_key}={params[size_key]!r} disagree")
        params[size_key] = converted
    unknown = sorted(set(params) - accepted)
    if unknown:
        raise ValueError(f"{kind}: unknown parameter(s) {unknown}; accepted: {sorted(accepted | {other_key})}")
    if kind == "needle" and "tip_angle_deg" not in params:
        if "diameter_mm" not in params:
            raise ValueError("needle: needs diameter_mm (or radius_mm)")
        return Needle.gokgol(params["diameter_mm"])
    missing = sorted(f.name for f in fields(cls)
                     if f.name not in params and f.default is MISSING and f.default_factory is MISSING)
    if missing:
        raise ValueError(f"{kind}: missing parameter(s) {missing}")
    return cls(**params)


def outline_mm(tool, tip_y_mm: float, x_range_mm: tuple[float, float], y_top_mm: float,
               samples: int = 600) -> list[np.ndarray]:
    """The tool's surface for a picture: the zero contour of its own :meth:`signed_distance` (so it cannot
    disagree with the contact), in the tool's frame (x from its axis), for x in ``x_range_mm`` and y from a
    little below the tip to ``y_top_mm``. A list of polylines, each an (n, 2) array; the sharp tip is rounded by
    the sampling, about (the box's width) / ``samples``."""
    import contourpy

    if not (x_range_mm[1] > x_range_mm[0] and y_top_mm > tip_y_mm):
        raise ValueError(f"outline_mm: an empty box, x in {x_range_mm}, y from {tip_y_mm} to {y_top_mm}")
    width = x_range_mm[1] - x_range_mm[0]
    x = np.linspace(x_range_mm[0], x_range_mm[1], samples)
    # fine over the tip, where the outline bends; the shaft above is straight
    tip_end = min(y_top_mm, tip_y_mm + 1.2 * tool.tip_length_mm + 0.05 * width)
    y = np.linspace(tip_y_mm - 0.05 * width, tip_end, samples)
    if y_top_mm > tip_end:
        y = np.concatenate([y, np.linspace(tip_end, y_top_mm, 50)[1:]])
    X, Y = np.meshgrid(x, y)
    gap, _, _ = tool.signed_distance(X, Y, tip_y_mm, NUMPY_OPS)
    return [line for line in contourpy.contour_generator(x, y, gap).lines(0.0) if len(line) > 1]
