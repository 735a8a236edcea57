"""Prony-series (generalised Maxwell) viscoelasticity composed around any elastic law (Gokgol 2012 eq. 6).

Convention (ANSYS's, which Gokgol used): the elastic base law gives the *instantaneous* response, and the
relaxation function is g(t) = alpha_inf + sum_j alpha_j exp(-t/tau_j) with alpha_inf = 1 - sum_j alpha_j, so in
small strain E_R(t) = E0 [1 - sum alpha_j] + E0 sum alpha_j exp(-t/tau_j) exactly as eq. (6).

Finite strain works on the second Piola-Kirchhoff stress (objective): with S0 = F^-1 P0 the base law's stress,

    S(t) = alpha_inf S0(t) + sum_j h_j(t),   h_j(t) = int_0^t alpha_j exp(-(t-s)/tau_j) dS0/ds ds,

and the exact exponential recursion for S0 linear in time over a step of length dt,

    h_j^{n+1} = a_j h_j^n + alpha_j g_j (S0^{n+1} - S0^n),  a_j = exp(-dt/tau_j),  g_j = (1 - a_j) tau_j / dt.

P = F S. In small strain (a base law with finite_strain False) F = I and S = sigma, and the recursion is the exact
convolution of eq. (6) for strains piecewise linear in time. The internal variables h_j and S0^n live at the
quadrature points and are overwritten only by :meth:`PronyState.commit`, after a step has converged.
"""

from __future__ import annotations

import math

import dolfinx.fem
import numpy as np
import ufl

from liverfx import _compat

from liverfx.materials.base import ConstantSets
from liverfx.materials.hyperelastic import ElasticLaw


def checked_series(alpha, tau_s) -> tuple[list[float], list[float]]:
    """A Prony series' relative moduli and time constants as floats, checked on plain numbers (ValueError
    "prony: ..."): the law checks its series with it, and a scenario a file's without building the law."""
    alpha, tau_s = [float(a) for a in alpha], [float(t) for t in tau_s]
    if len(alpha) != len(tau_s) or not alpha:
        raise ValueError(f"prony: alpha ({len(alpha)} values) and tau_s ({len(tau_s)} values) must be "
                         "non-empty and of the same length")
    for a in alpha:
        if not (0.0 < a < 1.0):
            raise ValueError(f"prony: relative modulus alpha = {a} must lie in (0, 1)")
    if sum(alpha) >= 1.0:
        raise ValueError(f"prony: sum(alpha) = {sum(alpha)} must be below 1 (positive long-term modulus)")
    for t in tau_s:
        if not (t > 0.0 and math.isfinite(t)):
            raise ValueError(f"prony: time constant tau_s = {t} must be positive")
    return alpha, tau_s


def _tensor(field):
    return ufl.as_matrix([[field[3 * i + j] for j in range(3)] for i in range(3)])


class Prony:
    """Prony series (``alpha`` relative moduli, ``tau_s`` times in s) around the elastic law ``base``."""

    name = "prony"

    def __init__(self, base: ElasticLaw, alpha, tau_s):
        self.base = base
        self.finite_strain = base.finite_strain
        self.alpha, self.tau_s = checked_series(alpha, tau_s)
        self._constant_sets = ConstantSets("prony")

    # -- values as fem.Constants (see materials.base) ---------------------------------------------------------
    def _arm_values(self) -> dict:
        return {**{f"alpha[{j}]": a for j, a in enumerate(self.alpha)},
                **{f"tau_s[{j}]": t for j, t in enumerate(self.tau_s)}}

    def use_constants(self, mesh) -> None:
        """The base law's parameters and each arm's alpha_j and tau_j as fem.Constants on ``mesh``."""
        self.base.use_constants(mesh)
        self._constant_sets.attach(mesh, self._arm_values())

    def arm_symbols(self, like=None):
        """[(alpha_j, tau_j)] as they enter a formula on the mesh of ``like`` (ufl.variables of the Constants; the
        floats before :meth:`use_constants`)."""
        values = self._arm_values()
        return [(self._constant_sets.symbol(f"alpha[{j}]", like, values),
                 self._constant_sets.symbol(f"tau_s[{j}]", like, values)) for j in range(len(self.alpha))]

    def set_values(self, *, alpha=None, tau_s=None) -> None:
        """New relative moduli and/or time constants (as many as the law has arms: the arm count shapes the
        internal variables); checked together, nothing changes on an error."""
        alpha = self.alpha if alpha is None else list(alpha)
        tau_s = self.tau_s if tau_s is None else list(tau_s)
        if len(alpha) != len(self.alpha) or len(tau_s) != len(self.tau_s):
            raise ValueError(f"prony: the law has {len(self.alpha)} arms; got {len(alpha)} alpha and {len(tau_s)} "
                             "tau_s values (a different arm count needs a new model)")
        self.alpha, self.tau_s = checked_series(alpha, tau_s)
        self._constant_sets.update(self._arm_values())

    @property
    def shear_modulus_MPa(self) -> float:
        """The instantaneous shear modulus: the base law's (the base gives the instantaneous response)."""
        return self.base.shear_modulus_MPa

    @property
    def instantaneous(self) -> ElasticLaw:
        """The elastic law of the instantaneous response (closed forms such as the channel energy use it)."""
        return self.base

    @property
    def alpha_infinity(self) -> float:
        return 1.0 - sum(self.alpha)

    def relaxation_modulus_ratio(self, t_s):
        """g(t) = E_R(t) / E0."""
        t_s = np.asarray(t_s, dtype=float)
        return self.alpha_infinity + sum(a * np.exp(-t_s / tau) for a, tau in zip(self.alpha, self.tau_s))

    def bind(self, store, dt):
        """Internal variables on ``store`` (a QuadratureStore); ``dt`` is the problem's time-step Constant."""
        return PronyState(self, store, dt)

    def __repr__(self) -> str:
        return f"Prony({self.base!r}, alpha={self.alpha}, tau_s={self.tau_s})"


class PronyState:
    def __init__(self, law: Prony, store, dt):
        self.law, self.store, self.dt = law, store, dt
        self.previous_base_stress = store.field("prony_S0_previous", (9,))
        self.arms = [store.field(f"prony_h{j}", (9,)) for j in range(len(law.alpha))]
        self._scratch = [store.field(f"prony_h{j}_new", (9,)) for j in range(len(law.alpha))]
        self._scratch_base = store.field("prony_S0_new", (9,))
        self._commit_expressions = None
        # 0 while a step is being solved, 1 once it is committed: stress() then returns the committed stress
        # (alpha_inf S0 + sum h_j) instead of applying the step's recursion a second time, so outputs evaluated
        # after a step (reaction forces, energies, fields) see the converged state.
        self._committed = dolfinx.fem.Constant(store.mesh, _compat.ScalarType(0.0))

    def _base_reference_stress(self, H):
        if not self.law.finite_strain:
            return self.law.base.stress(H)
        if hasattr(self.law.base, "second_piola_kirchhoff"):
            return self.law.base.second_piola_kirchhoff(H)
        return ufl.inv(ufl.Identity(3) + H) * self.law.base.stress(H)

    def _recursion(self, S0):
        """(alpha_j, decay_j, gain_j, h_j) of each arm over the step: h_j^{n+1} = decay_j h_j^n
        + alpha_j gain_j (S0^{n+1} - S0^n)."""
        for (alpha, tau), h in zip(self.law.arm_symbols(S0), self.arms):
            decay = ufl.exp(-self.dt / tau)
            yield alpha, decay, (1.0 - decay) * tau / self.dt, _tensor(h)

    def _arm_stresses(self, S0):
        S0_previous = _tensor(self.previous_base_stress)
        return [decay * h + alpha * gain * (S0 - S0_previous) for alpha, decay, gain, h in self._recursion(S0)]

    def prepare(self, t_next_s: float) -> None:
        self._flag_before_prepare = float(self._committed.value)
        self._committed.value = 0.0

    def rollback(self) -> None:
        """Forget a prepared, unconverged (or rejected) step: outputs see the committed state again."""
        self._committed.value = getattr(self, "_flag_before_prepare", float(self._committed.value))

    def stress(self, H):
        """P (finite strain) or sigma (small strain) at the end of the current step."""
        self._H = H  # the displacement gradient the problem solves for; commit evaluates it once converged
        S0 = self._base_reference_stress(H)
        # S = alpha_inf S0 + sum_j [(1 - c) (decay_j h_j + alpha_j gain_j (S0 - S0^n)) + c h_j], with S0 gathered
        # into one term: the Jacobian then differentiates S0 once instead of once per arm. With S0 from
        # second_piola_kirchhoff (no inverse of F), Gokgol's Mooney-Rivlin + Prony Jacobian assembles in 1.15 x
        # the elastic law's time, against 1.4 x per arm with F^-1 P0 (benchmarks/kernels.py).
        committed, S0_previous = self._committed, _tensor(self.previous_base_stress)
        weight, rest = 1.0, 0
        for alpha, decay, gain, h in self._recursion(S0):
            weight = weight - alpha + (1.0 - committed) * alpha * gain
            rest = rest + (1.0 - committed) * (decay * h - alpha * gain * S0_previous) + committed * h
        S = weight * S0 + rest
        if not self.law.finite_strain:
            return S
        return (ufl.Identity(3) + H) * S

    def commit(self, t_s: float) -> None:
        """Store h_j^{n+1} and S0^{n+1} of the converged state at time ``t_s``."""
        if self._commit_expressions is None:
            H = self._H
            S0 = self._base_reference_stress(H)
            flat = lambda T: ufl.as_vector([T[i, j] for i in range(3) for j in range(3)])  # noqa: E731
            self._commit_expressions = ([self.store.compile(flat(h)) for h in self._arm_stresses(S0)],
                                        self.store.compile(flat(S0)))
        arm_expressions, base_expression = self._commit_expressions
        # Evaluate everything from the old state first: h_j^{n+1} depends on S0^n.
        for expression, scratch in zip(arm_expressions, self._scratch):
            self.store.evaluate(expression, scratch)
        self.store.evaluate(base_expression, self._scratch_base)
        for arm, scratch in zip(self.arms, self._scratch):
            arm.x.array[:] = scratch.x.array
        self.previous_base_stress.x.array[:] = self._scratch_base.x.array
        self._committed.value = 1.0

    def reset(self) -> None:
        """Back to the undeformed start (the caller zeroes the store's fields: h_j = 0 and S0^0 = 0)."""
        self._committed.value = 0.0
        self._flag_before_prepare = 0.0

    # -- checkpointing (liverfx.checkpoint) -------------------------------------------------------------------
    def state(self) -> dict:
        """What a restart needs beyond the store's quadrature fields: h_j and S0^n *are* quadrature fields, which
        the checkpoint saves with the store, so this is the committed flag (outputs evaluated right after a
        restart must see the committed stress, as they would have without one)."""
        return {"kind": "prony", "num_arms": len(self.arms), "committed": float(self._committed.value)}

    def load_state(self, state: dict) -> None:
        kind, arms = str(np.asarray(state["kind"])), int(np.asarray(state["num_arms"]))
        if kind != "prony" or arms != len(self.arms):
            raise ValueError(f"prony state: kind = {kind!r} with num_arms = {arms} does not match this law's "
                             f"'prony' with {len(self.arms)} arms")
        committed = float(np.asarray(state["committed"]))
        if committed not in (0.0, 1.0):
            raise ValueError(f"prony state: committed = {committed!r} must be 0 or 1")
        self._committed.value = committed
