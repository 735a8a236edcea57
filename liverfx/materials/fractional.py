"""Kobayashi 2009's nonlinear fractional-derivative viscoelastic liver law (eqs. 1-8, 12-16).

    E(eps_r) d^k eps / dt^k = sigma,    E = E0 (eps_r < eps0),  E0 (1 + a (eps_r - eps0)^2) (eps_r >= eps0)

generalised to a continuum as sigma = E(eps_r) C_nu : D^k eps, with C_nu the isotropic stiffness of unit Young's
modulus and Poisson's ratio nu (eq. 5), small strain (the paper's FEM is linear-geometric), and the relative
strain of eq. (6), sqrt(2/9 sum_(i<j) (eps_i - eps_j)^2) = sqrt(2/3 dev(eps):dev(eps)), which needs no principal
strains. Two solution paths:

- **force-controlled, the paper's** (eq. 12): with the load history F(t), solve the *nonlinear elastic* problem
  E(eps_r) C_nu : eps = sigma under the virtual load F' = D^-k F (:meth:`KobayashiFractional.elastic_law` and
  :func:`virtual_load`). Newton with the exact tangent is eq. (15): in 1-D,
  d(E eps)/d eps = E0 [1 + a (eps - eps0)^2 + 2 a (eps - eps0) eps].
- **general** (displacement control too): the Caputo derivative of the strain history inside the UFL form, from
  the L1 scheme, D^k eps_n = c_n (eps_n - eps_{n-1}) + m_n, with the memory m_n from a history store
  (:mod:`liverfx.materials.fractional_history`): ``"full"`` (every past strain, O(n) per step) or ``"fast"``
  (sum of exponentials, bounded memory and O(1) cost per step).

The two paths coincide in the linear regime (E = E0); past eps0 they are different models (E evaluated at the
current strain multiplies D^k eps in one, eps in the other), and each is tested against its own scalar solution.

Table 1's header says G_o while the text speaks of E_0 for the in-vivo model; eq. (5) relates them by
E = 2 (1 + nu) G. We take the Table's values as E0 (the quantity eq. 8 and the FEM use): with nu = 0.5, E0 = 1200 Pa
is G = 400 Pa, exactly the linear-regime modulus Kobayashi reads off Fig. 3 for G, which supports that reading.
"""

from __future__ import annotations

import math
import time

import dolfinx.fem
import numpy as np
import ufl

from liverfx import _compat
from liverfx.materials.base import Parameter, ParametrisedMaterial
from liverfx.materials.fractional_history import (FullHistory, SumOfExponentialsHistory,
                                                  fractional_integral_piecewise_linear)
from liverfx.materials.hyperelastic import PA_TO_MPA

HISTORY_STORES = ("full", "fast")


def _strain_vector(eps):
    """(xx, yy, xy, zz): the components a 2-D problem's symmetric strain can have."""
    return ufl.as_vector([eps[0, 0], eps[1, 1], eps[0, 1], eps[2, 2]])


def _strain_tensor(vector):
    return ufl.as_matrix([[vector[0], vector[2], 0.0], [vector[2], vector[1], 0.0], [0.0, 0.0, vector[3]]])


class KobayashiFractional(ParametrisedMaterial):
    name = "kobayashi_fractional"
    finite_strain = False
    parameters = (
        Parameter("E0_Pa", "modulus of the linear regime", low=0.0, low_inclusive=False),
        Parameter("eps0", "relative strain where stiffening starts", low=0.0),
        Parameter("a_eps", "stiffening coefficient", low=0.0),
        Parameter("k", "order of the fractional derivative", low=0.0, high=1.0, low_inclusive=False,
                  high_inclusive=False),
        Parameter("poisson", "Poisson's ratio", low=-1.0, high=0.5, low_inclusive=False, high_inclusive=False,
                  default=0.45),
    )

    def __init__(self, *, history: str = "fast", history_max_time_s: float = 100.0,
                 history_min_step_s: float = 1e-3, history_rel_tolerance: float = 1e-7, **values):
        options = self.check_options(history=history, history_max_time_s=history_max_time_s,
                                     history_min_step_s=history_min_step_s,
                                     history_rel_tolerance=history_rel_tolerance)
        self.history = options["history"]
        self.history_max_time_s = options["history_max_time_s"]
        self.history_min_step_s = options["history_min_step_s"]
        self.history_rel_tolerance = options["history_rel_tolerance"]
        super().__init__(**values)

    @classmethod
    def check_options(cls, **options) -> dict:
        options = super().check_options(**options)
        if "history" in options and options["history"] not in HISTORY_STORES:
            raise ValueError(f"{cls.name}: history {options['history']!r} is not one of {HISTORY_STORES}")
        for name in ("history_max_time_s", "history_min_step_s", "history_rel_tolerance"):
            if name in options:
                options[name] = float(options[name])
        return options

    @property
    def shear_modulus_MPa(self) -> float:
        """Shear modulus of the linear regime, E0 / (2 (1 + nu)) (penalties and time-step estimates)."""
        return self.E0_Pa * PA_TO_MPA / (2.0 * (1.0 + self.poisson))

    # -- the law's pieces, as UFL of a small-strain tensor --------------------------------------------------
    def relative_strain(self, eps):
        d = ufl.dev(eps)
        return ufl.sqrt(2.0 / 3.0 * ufl.inner(d, d) + 1e-30)  # +1e-30: finite derivative at eps = 0

    def modulus_MPa(self, eps):
        er = self.relative_strain(eps)
        E0, eps0, a = (self.symbol("E0_Pa", er) * PA_TO_MPA, self.symbol("eps0", er), self.symbol("a_eps", er))
        return ufl.conditional(ufl.gt(er, eps0), E0 * (1.0 + a * (er - eps0) ** 2), E0)

    def unit_stiffness(self, eps):
        """C_nu : eps for unit Young's modulus."""
        nu = self.symbol("poisson", eps)
        lam, mu = nu / ((1 + nu) * (1 - 2 * nu)), 1.0 / (2 * (1 + nu))
        return lam * ufl.tr(eps) * ufl.Identity(3) + 2 * mu * eps

    def plane_stress_out_of_plane(self, in_plane_trace):
        """eps_zz with sigma_zz = 0: the law is a scalar times C_nu applied to a linear functional of the strain
        history, so eps_zz = -nu/(1-nu) (eps_xx + eps_yy) holds exactly, at every time."""
        nu = self.symbol("poisson", in_plane_trace)
        return -nu / (1.0 - nu) * in_plane_trace

    def scalar_modulus_Pa(self, relative_strain):
        """E(eps_r) in Pa, numpy (references and plots)."""
        er = np.asarray(relative_strain, dtype=float)
        return self.E0_Pa * np.where(er > self.eps0, 1.0 + self.a_eps * (er - self.eps0) ** 2, 1.0)

    # -- solution paths -----------------------------------------------------------------------------------------
    def elastic_law(self) -> "KobayashiElastic":
        """The nonlinear elastic law of the force-controlled path, loaded by :func:`virtual_load`."""
        return KobayashiElastic(self)

    def make_history(self, num_points: int):
        if self.history == "full":
            return FullHistory(self.k, num_points, (4,))
        return SumOfExponentialsHistory(self.k, num_points, (4,), min_step_s=self.history_min_step_s,
                                        max_time_s=self.history_max_time_s,
                                        rel_tolerance=self.history_rel_tolerance)

    def bind(self, store, dt):
        return FractionalState(self, store)


class KobayashiElastic:
    """sigma = E(eps_r) C_nu : eps: the elastic problem K(U) U = F' of eq. (12)."""

    finite_strain = False

    def __init__(self, law: KobayashiFractional):
        self.law = law

    def use_constants(self, mesh) -> None:
        self.law.use_constants(mesh)

    @property
    def shear_modulus_MPa(self) -> float:
        return self.law.shear_modulus_MPa

    def stress(self, H):
        eps = ufl.sym(H)
        return self.law.modulus_MPa(eps) * self.law.unit_stiffness(eps)

    def plane_stress_out_of_plane(self, in_plane_trace):
        return self.law.plane_stress_out_of_plane(in_plane_trace)

    def __repr__(self) -> str:
        return f"KobayashiElastic({self.law!r})"


def virtual_load(times_s, load_values, order: float, t_s: float) -> float:
    """F'(t) = D^-k F (eq. 12) for the piecewise-linear load through (times_s, load_values), at ``t_s``."""
    times_s = np.asarray(times_s, dtype=float)
    values = np.asarray(load_values, dtype=float)
    if times_s[0] != 0.0:
        raise ValueError(f"virtual_load: the load history must start at t = 0 s, not {times_s[0]}")
    if t_s < 0.0 or t_s > times_s[-1] * (1 + 1e-12):
        raise ValueError(f"virtual_load: t_s = {t_s} is outside the load history [0, {times_s[-1]}] s")
    grid = np.union1d(times_s[times_s <= t_s], [t_s])
    return float(fractional_integral_piecewise_linear(grid, np.interp(grid, times_s, values), order)[-1])


class FractionalState:
    """Internal variables of the general path: eps_{n-1}, the memory m_n and the committed D^k eps."""

    def __init__(self, law: KobayashiFractional, store):
        self.law, self.store = law, store
        mesh = store.mesh
        self.previous_strain = store.field("fractional_eps_previous", (4,))
        self.memory = store.field("fractional_memory", (4,))
        self.committed_derivative = store.field("fractional_Dk_committed", (4,))
        self._strain_scratch = store.field("fractional_eps_new", (4,))
        self.local_coefficient = dolfinx.fem.Constant(mesh, _compat.ScalarType(0.0))
        # See PronyState: 1 after commit, so outputs evaluated after a step see the committed D^k eps.
        self._committed = dolfinx.fem.Constant(mesh, _compat.ScalarType(0.0))
        self.history = law.make_history(store.values(self.previous_strain).shape[0])
        self._strain_expression = None
        self._pending = None
        #: Wall seconds of each step's history work (prepare + commit), for benchmarks/materials.py.
        self.history_seconds: list[float] = []

    def fractional_derivative(self, eps):
        step = self.local_coefficient * (_strain_vector(eps) - self.previous_strain) + self.memory
        vector = (1.0 - self._committed) * step + self._committed * self.committed_derivative
        return _strain_tensor(vector)

    def stress(self, H):
        eps = ufl.sym(H)
        self._eps = eps
        return self.law.modulus_MPa(eps) * self.law.unit_stiffness(self.fractional_derivative(eps))

    def prepare(self, t_next_s: float) -> None:
        start = time.perf_counter()
        coefficient, memory = self.history.coefficients(t_next_s)
        self.local_coefficient.value = coefficient
        self.store.values(self.memory)[:] = memory
        self._pending = (t_next_s, coefficient, memory)
        self._flag_before_prepare = float(self._committed.value)
        self._committed.value = 0.0
        self._prepare_seconds = time.perf_counter() - start

    def rollback(self) -> None:
        """Forget a prepared, unconverged (or rejected) step: outputs see the committed state again."""
        self._committed.value = getattr(self, "_flag_before_prepare", float(self._committed.value))
        self._pending = None

    def commit(self, t_s: float) -> None:
        if self._pending is None or not math.isclose(self._pending[0], t_s, rel_tol=1e-12, abs_tol=1e-15):
            raise RuntimeError(f"fractional law: commit at t = {t_s} s without a prepared step to that time")
        start = time.perf_counter()
        if self._strain_expression is None:
            self._strain_expression = self.store.compile(_strain_vector(self._eps))
        strain = self.store.evaluate(self._strain_expression, self._strain_scratch)
        _, coefficient, memory = self._pending
        previous = self.store.values(self.previous_strain)
        self.store.values(self.committed_derivative)[:] = coefficient * (strain - previous) + memory
        self.history.commit(t_s, strain.copy())
        previous[:] = strain
        self._committed.value = 1.0
        self._pending = None
        self.history_seconds.append(self._prepare_seconds + time.perf_counter() - start)

    def reset(self) -> None:
        """Back to the undeformed start (the caller zeroes the store's fields): a new, empty history, built from
        the law's current order k (a changed k gets its own kernel)."""
        self.history = self.law.make_history(self.store.values(self.previous_strain).shape[0])
        self.local_coefficient.value = 0.0
        self._committed.value = 0.0
        self._flag_before_prepare = 0.0
        self._pending = None
        self.history_seconds = []

    # -- checkpointing (liverfx.checkpoint) -------------------------------------------------------------------
    def state(self) -> dict:
        """What a restart needs beyond the store's quadrature fields (eps_{n-1}, m_n and the committed D^k eps are
        fields, saved with the store): the history store, the step coefficient, the committed flag and a prepared
        but uncommitted step if there is one. Only np.savez-able values (str, numbers, arrays, nested dicts)."""
        state = {"kind": self.law.name, "history": self.history.state(),
                 "local_coefficient": float(self.local_coefficient.value),
                 "committed": float(self._committed.value)}
        if self._pending is not None:
            t_next_s, coefficient, memory = self._pending
            state["pending"] = {"t_next_s": t_next_s, "coefficient": coefficient, "memory": memory.copy(),
                                "flag_before_prepare": self._flag_before_prepare}
        return state

    def load_state(self, state: dict) -> None:
        kind = str(np.asarray(state["kind"]))
        if kind != self.law.name:
            raise ValueError(f"fractional state: kind = {kind!r} does not match this law's {self.law.name!r}")
        committed = float(np.asarray(state["committed"]))
        if committed not in (0.0, 1.0):
            raise ValueError(f"fractional state: committed = {committed!r} must be 0 or 1")
        pending = None
        if "pending" in state:
            p = state["pending"]
            memory = np.array(p["memory"], dtype=float)
            if memory.shape != self.history.shape:
                raise ValueError(f"fractional state: pending memory has shape {memory.shape}, expected "
                                 f"{self.history.shape}")
            pending = (float(np.asarray(p["t_next_s"])), float(np.asarray(p["coefficient"])), memory)
        self.history.load_state(state["history"])  # validates before it changes anything
        self.local_coefficient.value = float(np.asarray(state["local_coefficient"]))
        self._committed.value = committed
        self._pending = pending
        if pending is not None:
            self._flag_before_prepare = float(np.asarray(state["pending"]["flag_before_prepare"]))
