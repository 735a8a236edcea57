"""A soft (or stiff) inclusion on a fixed mesh: the tissue's law scaled by a smooth indicator of a disc.

    P = s(X) P_tissue(H),    s = 1 - (1 - q) chi,    chi = (1 - tanh((|X - c| - R) / w)) / 2,

with X the reference position (mm), c = (x_mm, y_mm) the centre, R = ``radius_mm``, q = ``stiffness_ratio`` and w
= ``transition_mm`` the width of the edge (chi falls from 0.88 to 0.12 across 2 w). In the axisymmetric block the
disc is a sphere when x_mm = 0 (on the axis) and a ring otherwise; in the plane slab a cylinder through the
thickness. Every stiffness of a liverfx law is linear in its ``*_Pa`` parameters (Mooney-Rivlin's and the
neo-Hookean energies, Hooke's and Kobayashi's laws, the Prony arms acting on the elastic stress), so scaling the
stress is the law with every modulus times s: ``MaterialSpec.scaled`` at each point. The plane-stress thickness
strain (sigma_zz = 0) does not depend on s, and the internal variables are the tissue law's own.

Unlike the meshed inclusion (``[geometry] inclusion_center_mm``, :mod:`liverfx.materials.cellwise`), its centre,
size and stiffness are ``fem.Constant``s: a new position is a new number, not a new mesh, which is what fitting them
needs (the discrepancy workflow's ``soft_inclusion``).
"""

from __future__ import annotations

import ufl

from liverfx.materials.base import Parameter, ParametrisedMaterial

#: In |X - c| = sqrt(... + eps^2): a finite derivative with respect to the centre at the centre itself.
CENTRE_EPS_MM = 1e-6


class SoftInclusion(ParametrisedMaterial):
    """``tissue`` (any liverfx law) with the stiffness of a disc scaled by ``stiffness_ratio``."""

    name = "soft_inclusion"
    parameters = (
        Parameter("x_mm", "centre's x (the radius r in the axisymmetric block)"),
        Parameter("y_mm", "centre's y (height above the base)"),
        Parameter("radius_mm", "radius of the region", low=0.0, low_inclusive=False),
        Parameter("stiffness_ratio", "the region's stiffness / the tissue's", low=0.0, low_inclusive=False),
        Parameter("transition_mm", "width of the region's smooth edge", low=0.0, low_inclusive=False),
    )

    def __init__(self, tissue, **values):
        self.tissue = tissue
        self.finite_strain = bool(getattr(tissue, "finite_strain", True))
        super().__init__(**values)
        if hasattr(tissue, "plane_stress_out_of_plane"):
            self.plane_stress_out_of_plane = tissue.plane_stress_out_of_plane
        if hasattr(tissue, "bind"):
            self.bind = self._bind
        if hasattr(tissue, "isochoric_energy"):
            self.has_isochoric_split = True
            self.isochoric_energy = lambda I1b, I2b: self.factor(I1b) * tissue.isochoric_energy(I1b, I2b)
            self.bulk_modulus_symbol_MPa = lambda J: self.factor(J) * tissue.bulk_modulus_symbol_MPa(J)

    @property
    def shear_modulus_MPa(self) -> float:
        """The tissue's (contact penalties and the like are the tissue's)."""
        return self.tissue.shear_modulus_MPa

    @property
    def instantaneous(self):
        return self.tissue.instantaneous

    def use_constants(self, mesh) -> None:
        super().use_constants(mesh)
        self.tissue.use_constants(mesh)

    def indicator(self, like):
        """chi at the reference position of the mesh of UFL expression ``like``."""
        X = ufl.SpatialCoordinate(ufl.domain.extract_unique_domain(like))
        x, y, R, w = (self.symbol(name, like) for name in ("x_mm", "y_mm", "radius_mm", "transition_mm"))
        distance = ufl.sqrt((X[0] - x) ** 2 + (X[1] - y) ** 2 + CENTRE_EPS_MM ** 2)
        return 0.5 * (1.0 - ufl.tanh((distance - R) / w))

    def factor(self, like):
        return 1.0 - (1.0 - self.symbol("stiffness_ratio", like)) * self.indicator(like)

    def stress(self, H):
        return self.factor(H) * self.tissue.stress(H)

    def _bind(self, store, dt):
        return ScaledState(self, self.tissue.bind(store, dt))

    def __repr__(self) -> str:
        inner = ", ".join(f"{k}={v:g}" for k, v in self.values.items())
        return f"SoftInclusion({inner}; in {self.tissue!r})"


class ScaledState:
    """The tissue's internal variables, its stress scaled by the inclusion's factor; the rest (prepare, commit,
    rollback, reset, checkpoint state) is the tissue state's."""

    def __init__(self, law: SoftInclusion, state):
        self.law, self.state_of_tissue = law, state

    def stress(self, H):
        return self.law.factor(H) * self.state_of_tissue.stress(H)

    def __getattr__(self, name):
        return getattr(self.state_of_tissue, name)
