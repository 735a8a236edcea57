"""Elastic laws as strain-energy functions of the 3x3 displacement gradient H (see :mod:`liverfx.kinematics`).

Parameters are given in Pa (the papers' unit) and used in MPa (N/mm^2), liverfx's stress unit with mm lengths.
Every law exposes ``strain_energy(H)`` (MPa) and ``stress(H)`` = dW/dH: the Cauchy stress in small strain, the
first Piola-Kirchhoff stress in finite strain. The residual of any problem is then int P : grad v, whatever the
dimension mode, so one law serves plane strain, plane stress and axisymmetry.
"""

from __future__ import annotations

import abc
import math
from typing import Callable, ClassVar, Mapping

import ufl

from liverfx.materials.base import Parameter, ParametrisedMaterial, is_ufl

PA_TO_MPA = 1e-6

VOLUMETRIC_FORMS = ("log_barrier", "quadratic")

#: |C_ij| bound of the Mooney-Rivlin coefficients: 1 MPa, a thousand times the stiffest soft-tissue fits (liver
#: coefficients are 0.1-10 kPa); a fit that runs into it has lost the data, not found a stiffer liver.
COEFFICIENT_BOUND_PA = 1e6


def _volumetric_energy(J, bulk_modulus_MPa, form: str):
    """U(J). ``log_barrier`` = k/4 (J^2 - 1 - 2 ln J) grows without bound as J -> 0, unlike k/2 (J - 1)^2
    (``quadratic``, the ANSYS/FEBio "uncoupled" default) which is a weak barrier against inverted elements."""
    if form == "log_barrier":
        log = ufl.ln if is_ufl(J) else math.log
        return 0.25 * bulk_modulus_MPa * (J * J - 1.0 - 2.0 * log(J))
    if form == "quadratic":
        return 0.5 * bulk_modulus_MPa * (J - 1.0) ** 2
    raise ValueError(f"volumetric form {form!r} is not one of {VOLUMETRIC_FORMS}")


class ElasticLaw(ParametrisedMaterial, abc.ABC):
    """Base of the elastic laws: ``stress`` is the derivative of ``strain_energy``."""

    finite_strain: ClassVar[bool] = True

    @abc.abstractmethod
    def strain_energy(self, H):
        """W(H) in MPa."""

    def stress(self, H):
        H = ufl.variable(H)
        return ufl.diff(self.strain_energy(H), H)

    @property
    @abc.abstractmethod
    def shear_modulus_MPa(self) -> float:
        """Initial (small-strain) shear modulus, for Prony scaling, penalties and time-step estimates."""

    @property
    @abc.abstractmethod
    def bulk_modulus_MPa(self) -> float:
        """Initial bulk modulus."""


class LinearElastic(ElasticLaw):
    """Small-strain isotropic linear elasticity, W = lambda/2 tr(eps)^2 + mu eps:eps."""

    name = "linear_elastic"
    finite_strain = False
    parameters = (
        Parameter("E_Pa", "Young's modulus", low=0.0, low_inclusive=False),
        Parameter("poisson", "Poisson's ratio", low=-1.0, high=0.5, low_inclusive=False, high_inclusive=False),
    )

    @property
    def shear_modulus_MPa(self) -> float:
        return self.E_Pa * PA_TO_MPA / (2.0 * (1.0 + self.poisson))

    @property
    def bulk_modulus_MPa(self) -> float:
        return self.E_Pa * PA_TO_MPA / (3.0 * (1.0 - 2.0 * self.poisson))

    @property
    def lame_lambda_MPa(self) -> float:
        return self.bulk_modulus_MPa - 2.0 * self.shear_modulus_MPa / 3.0

    def _lame_MPa(self, like=None):
        """(lambda, mu) from the parameters' symbols (UFL of the Constants, or floats)."""
        E, nu = self.symbol("E_Pa", like) * PA_TO_MPA, self.symbol("poisson", like)
        return E * nu / ((1.0 + nu) * (1.0 - 2.0 * nu)), E / (2.0 * (1.0 + nu))

    def plane_stress_out_of_plane(self, in_plane_trace):
        """eps_zz for sigma_zz = 0."""
        nu = self.symbol("poisson", in_plane_trace)
        return -nu / (1.0 - nu) * in_plane_trace

    def strain_energy(self, H):
        eps = ufl.sym(H)
        lam, mu = self._lame_MPa(eps)
        return 0.5 * lam * ufl.tr(eps) ** 2 + mu * ufl.inner(eps, eps)

    def stress(self, H):
        eps = ufl.sym(H)
        lam, mu = self._lame_MPa(eps)
        return lam * ufl.tr(eps) * ufl.Identity(3) + 2.0 * mu * eps


def _isochoric_invariants(J, C):
    """(I1b, I2b) of the right Cauchy-Green tensor C with volume ratio J."""
    I1 = ufl.tr(C)
    I2 = 0.5 * (I1 * I1 - ufl.tr(C * C))
    return J ** (-2.0 / 3.0) * I1, J ** (-4.0 / 3.0) * I2


def deviatoric_invariants(H):
    """(J, I1b, I2b) of F = I + H."""
    F = ufl.Identity(3) + H
    J = ufl.det(F)
    return (J, *_isochoric_invariants(J, F.T * F))


class _DecoupledLaw(ElasticLaw):
    """An isochoric energy of (I1b, I2b) plus a volumetric U(J) with the bulk modulus ``bulk_modulus_Pa``.

    The isochoric energy and the shear modulus are classmethods of the parameter values as well, so that closed
    forms can evaluate them on plain numbers without building the law (:class:`DecoupledLawValues`)."""

    has_isochoric_split = True

    def __init__(self, volumetric: str = "log_barrier", **values):
        self.volumetric = self.check_options(volumetric=volumetric)["volumetric"]
        super().__init__(**values)

    @classmethod
    def check_options(cls, **options) -> dict:
        options = super().check_options(**options)
        if "volumetric" in options and options["volumetric"] not in VOLUMETRIC_FORMS:
            raise ValueError(f"{cls.name}: volumetric {options['volumetric']!r} is not one of {VOLUMETRIC_FORMS}")
        return options

    @property
    def bulk_modulus_MPa(self) -> float:
        return self.bulk_modulus_Pa * PA_TO_MPA

    def bulk_modulus_symbol_MPa(self, like=None):
        """The bulk modulus in a form (UFL of its Constant) or as a float (``like`` a float)."""
        return self.symbol("bulk_modulus_Pa", like) * PA_TO_MPA

    @classmethod
    @abc.abstractmethod
    def isochoric_energy_from(cls, parameter: Callable[[str], object], I1b, I2b):
        """The isochoric part of W in MPa, ``parameter(name)`` giving each parameter as it enters the formula."""

    @classmethod
    @abc.abstractmethod
    def shear_modulus_MPa_from(cls, values: Mapping[str, float]) -> float:
        """The initial shear modulus for the parameter values ``values``."""

    def isochoric_energy(self, I1b, I2b):
        """The isochoric part of W in MPa: UFL for UFL invariants, a float (array) for floats (arrays)."""
        return self.isochoric_energy_from(lambda name: self.symbol(name, I1b), I1b, I2b)

    @property
    def shear_modulus_MPa(self) -> float:
        return self.shear_modulus_MPa_from(self.values)

    def _energy(self, J, I1b, I2b):
        return self.isochoric_energy(I1b, I2b) + _volumetric_energy(J, self.bulk_modulus_symbol_MPa(J),
                                                                   self.volumetric)

    def strain_energy(self, H):
        return self._energy(*deviatoric_invariants(H))

    def second_piola_kirchhoff(self, H):
        """The second Piola-Kirchhoff stress S = 2 dW/dC (C = F^T F), differentiated in C: the same stress as
        F^-1 stress(H), with a cheaper Jacobian (no inverse of F in the form). J = sqrt(det C) is |det F|: at a
        Newton iterate that inverts an element this gives the mirror image's stress, where stress(H) gives NaN;
        a converged inverted state is still refused by the stepper's det F check."""
        F = ufl.Identity(3) + H
        C = ufl.variable(F.T * F)
        J = ufl.sqrt(ufl.det(C))
        return 2.0 * ufl.diff(self._energy(J, *_isochoric_invariants(J, C)), C)


class MooneyRivlin5(_DecoupledLaw):
    """Five-term Mooney-Rivlin (Gokgol 2012 eq. 5) in the deviatoric invariants, plus a volumetric term.

    W = C10 (I1b-3) + C01 (I2b-3) + C20 (I1b-3)^2 + C11 (I1b-3)(I2b-3) + C02 (I2b-3)^2 + U(J).
    The printed eq. (5) has C11 (I1-3) with the (I2-3) factor missing; we take the ANSYS 5-parameter form, which
    has it (a second linear I1 term would merely add to C10). Initial shear modulus mu0 = 2 (C10 + C01).
    """

    name = "mooney_rivlin_5"
    parameters = (
        Parameter("C10_Pa", "coefficient of (I1b-3)", low=-COEFFICIENT_BOUND_PA, high=COEFFICIENT_BOUND_PA),
        Parameter("C01_Pa", "coefficient of (I2b-3)", low=-COEFFICIENT_BOUND_PA, high=COEFFICIENT_BOUND_PA),
        Parameter("C20_Pa", "coefficient of (I1b-3)^2", low=-COEFFICIENT_BOUND_PA, high=COEFFICIENT_BOUND_PA,
                  default=0.0),
        Parameter("C11_Pa", "coefficient of (I1b-3)(I2b-3)", low=-COEFFICIENT_BOUND_PA, high=COEFFICIENT_BOUND_PA,
                  default=0.0),
        Parameter("C02_Pa", "coefficient of (I2b-3)^2", low=-COEFFICIENT_BOUND_PA, high=COEFFICIENT_BOUND_PA,
                  default=0.0),
        Parameter("bulk_modulus_Pa", "bulk modulus of the volumetric term", low=0.0, low_inclusive=False),
    )

    @classmethod
    def check_values(cls, values: Mapping[str, float]) -> None:
        if values["C10_Pa"] + values["C01_Pa"] <= 0.0:
            raise ValueError(f"{cls.name}: C10_Pa + C01_Pa = {values['C10_Pa'] + values['C01_Pa']} must be positive "
                             "(initial shear modulus 2(C10+C01))")

    @classmethod
    def shear_modulus_MPa_from(cls, values: Mapping[str, float]) -> float:
        return 2.0 * (values["C10_Pa"] + values["C01_Pa"]) * PA_TO_MPA

    @classmethod
    def isochoric_energy_from(cls, parameter, I1b, I2b):
        a, b = I1b - 3.0, I2b - 3.0
        c = {k: parameter(k) * PA_TO_MPA for k in ("C10_Pa", "C01_Pa", "C20_Pa", "C11_Pa", "C02_Pa")}
        return (c["C10_Pa"] * a + c["C01_Pa"] * b + c["C20_Pa"] * a * a + c["C11_Pa"] * a * b
                + c["C02_Pa"] * b * b)


class NeoHookean(_DecoupledLaw):
    """Compressible neo-Hookean, W = mu/2 (I1b - 3) + U(J)."""

    name = "neo_hookean"
    parameters = (
        Parameter("shear_modulus_Pa", "initial shear modulus mu", low=0.0, low_inclusive=False),
        Parameter("bulk_modulus_Pa", "bulk modulus of the volumetric term", low=0.0, low_inclusive=False),
    )

    @classmethod
    def shear_modulus_MPa_from(cls, values: Mapping[str, float]) -> float:
        return values["shear_modulus_Pa"] * PA_TO_MPA

    @classmethod
    def isochoric_energy_from(cls, parameter, I1b, I2b):
        return 0.5 * parameter("shear_modulus_Pa") * PA_TO_MPA * (I1b - 3.0)


class DecoupledLawValues:
    """A decoupled law's class and plain parameter values, with its closed forms on numbers (shear modulus,
    isochoric energy) and no law object: what liverfx.fracture's channel energy reads of a law, for a scenario
    that derives its channel radius while it reads a file."""

    def __init__(self, law_class: type[_DecoupledLaw], values: Mapping[str, float]):
        self.law_class, self.values = law_class, dict(values)

    @property
    def instantaneous(self) -> "DecoupledLawValues":
        return self

    @property
    def shear_modulus_MPa(self) -> float:
        return self.law_class.shear_modulus_MPa_from(self.values)

    def isochoric_energy(self, I1b, I2b):
        return self.law_class.isochoric_energy_from(self.values.__getitem__, I1b, I2b)

    def __repr__(self) -> str:
        return f"DecoupledLawValues({self.law_class.__name__}, {self.values})"
