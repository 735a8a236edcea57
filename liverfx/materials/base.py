"""Parameters with units and valid ranges, checked when a material is built (after FEBio's material classes).

A law's parameter values live in two places that :meth:`ParametrisedMaterial.set_values` keeps equal: Python
floats (``law.C10_Pa``, ``law.values``), for derived numbers such as a penalty stiffness or a closed form, and,
once a problem calls :meth:`ParametrisedMaterial.use_constants` with its mesh, one ``dolfinx.fem.Constant`` per
parameter, which is what the UFL forms contain (:meth:`ParametrisedMaterial.symbol`). A new value is then a new
number in a Constant: no form is compiled again. Each Constant is wrapped in one ``ufl.variable`` so that a form
can be differentiated with respect to it (``ufl.diff``; ``ufl.derivative`` refuses a Constant).
"""

from __future__ import annotations

import inspect
import math
from dataclasses import dataclass
from typing import ClassVar, Mapping

import ufl
from ufl.core.expr import Expr as _UFLExpr


def is_ufl(value) -> bool:
    """True for a UFL expression (a law then returns UFL built on its Constants), False for floats and arrays."""
    return isinstance(value, _UFLExpr)


@dataclass(frozen=True)
class Parameter:
    """A material parameter: its name carries its unit (``C10_Pa``, ``tau_s``); ``low``/``high`` bound it."""

    name: str
    description: str
    low: float = -math.inf
    high: float = math.inf
    low_inclusive: bool = True
    high_inclusive: bool = True
    default: float | None = None

    def check(self, owner: str, value) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise TypeError(f"{owner}: parameter {self.name} must be a number, got {value!r}")
        value = float(value)
        below = value < self.low or (value == self.low and not self.low_inclusive)
        above = value > self.high or (value == self.high and not self.high_inclusive)
        if not math.isfinite(value) or below or above:
            lo = "[" if self.low_inclusive else "("
            hi = "]" if self.high_inclusive else ")"
            raise ValueError(f"{owner}: parameter {self.name} = {value!r} is outside {lo}{self.low}, {self.high}{hi} "
                             f"({self.description})")
        return value


class ConstantSets:
    """One ``fem.Constant`` (wrapped in one ``ufl.variable``) per named value and mesh, kept equal to the floats."""

    def __init__(self, owner: str):
        self.owner = owner
        self._sets: dict = {}  # ufl domain -> (constants, variables)
        self._last = None

    def attach(self, mesh, values: dict) -> None:
        import dolfinx.fem

        from liverfx import _compat

        domain = mesh.ufl_domain()
        if domain not in self._sets:
            constants = {name: dolfinx.fem.Constant(mesh, _compat.ScalarType(value)) for name, value in values.items()}
            self._sets[domain] = (constants, {name: ufl.variable(c) for name, c in constants.items()})
        self._last = domain

    def _set_for(self, like):
        if like is not None:
            domain = ufl.domain.extract_unique_domain(like)
            if domain is not None:
                if domain not in self._sets:
                    raise ValueError(f"{self.owner}: the law has no Constants on the mesh of this expression; the "
                                     "problem must call use_constants(mesh) before it builds forms")
                return self._sets[domain]
        return self._sets[self._last]

    def symbol(self, name: str, like, values: dict):
        if not self._sets or (like is not None and not is_ufl(like)):
            return values[name]
        return self._set_for(like)[1][name]

    def variables(self) -> dict:
        return dict(self._sets[self._last][1]) if self._sets else {}

    def update(self, values: dict) -> None:
        for constants, _ in self._sets.values():
            for name, value in values.items():
                constants[name].value = value


class ParametrisedMaterial:
    """Base: subclasses list ``parameters``; values are checked and stored as attributes of the same names."""

    name: ClassVar[str] = "material"
    parameters: ClassVar[tuple[Parameter, ...]] = ()
    #: Whether W is an isochoric energy plus a volumetric U(J), which the mixed (u-p) formulation needs.
    has_isochoric_split: ClassVar[bool] = False

    def __init__(self, **values):
        known = {p.name: p for p in self.parameters}
        unknown = sorted(set(values) - set(known))
        if unknown:
            raise ValueError(f"{self.name}: unknown parameter(s) {unknown}; expected {sorted(known)}")
        self.values: dict[str, float] = {}
        self._constant_sets = ConstantSets(self.name)
        for parameter in self.parameters:
            if parameter.name in values:
                value = values[parameter.name]
            elif parameter.default is not None:
                value = parameter.default
            else:
                raise ValueError(f"{self.name}: missing parameter {parameter.name} ({parameter.description})")
            self.values[parameter.name] = parameter.check(self.name, value)
            setattr(self, parameter.name, self.values[parameter.name])
        self.validate()

    def validate(self) -> None:
        """Checks that involve several parameters; raise ValueError naming them."""
        self.check_values(self.values)

    # -- checks on plain numbers: a scenario file is checked with these without building its law ----------------
    @classmethod
    def check_values(cls, values: Mapping[str, float]) -> None:
        """The checks that involve several parameters (each parameter's own range is its :class:`Parameter`'s), on
        ``values`` (every parameter by name): ValueError naming them."""

    @classmethod
    def option_names(cls) -> tuple[str, ...]:
        """The constructor's keyword options (``volumetric``, ``history``, ...); the parameters come in through
        ``**values``."""
        names: list[str] = []
        for klass in cls.__mro__:
            init = klass.__dict__.get("__init__")
            if init is None:
                continue
            for p in inspect.signature(init).parameters.values():
                if p.name != "self" and p.kind not in (p.VAR_KEYWORD, p.VAR_POSITIONAL) and p.name not in names:
                    names.append(p.name)
        return tuple(names)

    @classmethod
    def check_options(cls, **options) -> dict:
        """``options`` (some of :meth:`option_names`, the others keep the constructor's defaults) checked and
        converted as the constructor takes them: ValueError naming a bad one."""
        unknown = sorted(set(options) - set(cls.option_names()))
        if unknown:
            raise ValueError(f"{cls.name}: unknown option(s) {unknown}; expected {sorted(cls.option_names())}")
        return dict(options)

    @property
    def instantaneous(self) -> "ParametrisedMaterial":
        """The law of the instantaneous response: the law itself (a viscous wrapper returns its elastic base)."""
        return self

    # -- values as fem.Constants -----------------------------------------------------------------------------
    def use_constants(self, mesh) -> None:
        """Hold every parameter in a ``fem.Constant`` on ``mesh``; the forms built afterwards on that mesh use them
        (a law shared by problems on several meshes has one set per mesh, all kept equal)."""
        self._constant_sets.attach(mesh, self.values)

    def symbol(self, name: str, like=None):
        """The parameter in a formula: the ``ufl.variable`` of its Constant on the mesh of ``like`` when ``like``
        is UFL (the last attached mesh's for None), its float when ``like`` is a number or an array or the law has
        no Constants. One formula then serves UFL and numpy, as geometry.tools' ops do."""
        return self._constant_sets.symbol(name, like, self.values)

    def variables(self) -> dict:
        """name -> the ufl.variable the forms contain, for ufl.diff (the mesh attached last)."""
        return self._constant_sets.variables()

    def set_values(self, **values) -> None:
        """New values, checked one by one and together (validate()); on any error nothing changes."""
        known = {p.name: p for p in self.parameters}
        unknown = sorted(set(values) - set(known))
        if unknown:
            raise ValueError(f"{self.name}: unknown parameter(s) {unknown}; expected {sorted(known)}")
        checked = {name: known[name].check(self.name, value) for name, value in values.items()}
        before = dict(self.values)
        self._assign(checked)
        try:
            self.validate()
        except ValueError:
            self._assign(before)
            raise

    def _assign(self, values: dict) -> None:
        for name, value in values.items():
            self.values[name] = value
            setattr(self, name, value)
        self._constant_sets.update(values)

    def __repr__(self) -> str:
        inner = ", ".join(f"{k}={v:g}" for k, v in self.values.items())
        return f"{type(self).__name__}({inner})"
