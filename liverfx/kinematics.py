"""Kinematics of the 2-D dimension modes, written so that a material law sees only 3x3 tensors.

Every law in liverfx is a function of the 3x3 displacement gradient H = grad u (small strain: eps = sym H; finite
strain: F = I + H). This module builds H from the 2-D displacement for each mode:

- ``plane_strain``: H33 = 0; out-of-plane thickness t (mm) scales the measure, so forces are totals in N.
- ``plane_stress``: H33 is fixed by the zero out-of-plane stress condition and the problem passes it in (see
  ``out_of_plane``): in closed form from the in-plane strain for the small-strain laws, otherwise as a further
  unknown field with P33 = 0 imposed weakly (:mod:`liverfx.problem`); the measure is t dx.
- ``axisymmetric``: x = (r, z), H33 = u_r / r (the hoop term), and the measure is 2 pi r dx, so integrals are
  over the full revolved body and forces are totals in N.

Units: mm for lengths, so with stresses in MPa (N/mm^2) the assembled forces are in N and energies in N mm (mJ).
"""

from __future__ import annotations

import math

import dolfinx.fem
import ufl

from liverfx import _compat

MODES = ("plane_strain", "plane_stress", "axisymmetric")


class Kinematics:
    """Dimension mode of a 2-D problem: the 3x3 gradient of a 2-D field and the integration weight."""

    def __init__(self, mesh, mode: str, thickness_mm: float = 1.0):
        if mode not in MODES:
            raise ValueError(f"kinematics mode {mode!r} is not one of {MODES}")
        if mesh.geometry.dim != 2:
            raise ValueError(f"kinematics needs a 2-D mesh, got geometric dimension {mesh.geometry.dim}")
        if mode != "axisymmetric" and not (thickness_mm > 0 and math.isfinite(thickness_mm)):
            raise ValueError(f"thickness_mm must be positive, got {thickness_mm!r}")
        self.mesh = mesh
        self.mode = mode
        # a Constant: a new thickness compiles nothing (it scales the plane model's forces and energies)
        self.thickness = dolfinx.fem.Constant(mesh, _compat.ScalarType(thickness_mm))
        self.x = ufl.SpatialCoordinate(mesh)

    @property
    def thickness_mm(self) -> float:
        return float(self.thickness.value)

    @thickness_mm.setter
    def thickness_mm(self, value: float) -> None:
        if not (value > 0 and math.isfinite(value)):
            raise ValueError(f"thickness_mm must be positive, got {value!r}")
        self.thickness.value = value

    @property
    def axisymmetric(self) -> bool:
        return self.mode == "axisymmetric"

    @property
    def needs_out_of_plane_unknown(self) -> bool:
        return self.mode == "plane_stress"

    @property
    def weight(self):
        """Factor turning ``dx`` into the volume element of the 3-D body (2 pi r or the thickness)."""
        if self.axisymmetric:
            return 2.0 * math.pi * self.x[0]
        return self.thickness

    def grad(self, u, out_of_plane=None):
        """3x3 gradient of the 2-D vector field ``u``; ``out_of_plane`` is H33 in plane stress."""
        g = ufl.grad(u)
        if self.axisymmetric:
            h33 = u[0] / self.x[0]
        elif self.mode == "plane_stress":
            if out_of_plane is None:
                raise ValueError("plane_stress: pass the out-of-plane gradient H33 (an unknown of the problem)")
            h33 = out_of_plane
        else:
            h33 = 0.0
        return ufl.as_matrix([[g[0, 0], g[0, 1], 0.0],
                              [g[1, 0], g[1, 1], 0.0],
                              [0.0, 0.0, h33]])

    def deformation_gradient(self, u, out_of_plane=None):
        return ufl.Identity(3) + self.grad(u, out_of_plane)

    def small_strain(self, u, out_of_plane=None):
        return ufl.sym(self.grad(u, out_of_plane))
