"""Crack advance by node release along a straight path (Gokgol 2012 section 4), with energy-based decisions.

The crack runs along a straight facet group (the symmetry line of a half slab, or the axis / channel wall of the
axisymmetric block) from the tissue's front surface inwards. Until released, the dofs of that line are held by a
symmetry condition (the normal displacement component is zero). The crack *front* is the outermost vertex still
held; the crack length is the distance from the surface to it. A release moves the front to the next station
(:meth:`CrackPath._next_index`: the next vertex, or with ``increment_mm`` the first vertex at least that far
inwards, so one release may pass several vertices) and frees every dof between the old and the new front (vertex
and P2 mid-edge dofs alike), which adds ``area_per_length_mm`` x (the distance moved) of crack area (thickness in
the plane case, needle circumference pi d in axisymmetry). A path may start cut (``precut_mm``: a first
insertion's cut, or a model in which the needle follows a cut path and punctures nothing): those stations are free
from the start, cost nothing and are not counted as released.

How the rule maps onto the paper. Gokgol writes W_f = J x (crack area) and W_v = (total work) - W_f and
releases "when W_f exceeds W_v". Read literally that compares two works that are not energies of the same
thing; what the rule expresses is Griffith's: a node goes when the energy that becomes available for fracture
reaches the fracture energy its release costs. liverfx measures that energy directly: the release of the next
node is solved as a trial; the energy it frees is the work its reaction does while relaxing to zero (the
constraint work of :mod:`liverfx.energy`, the virtual-crack-closure value), and the energy available for
fracture is that plus whatever earlier releases freed beyond their cost (the surplus since the last release).
If available >= J x (added area) the release is accepted, the surplus carries on, and the next node is tried
in the same step; otherwise the trial is rolled back and the step ends. Everything the tool did that did not
go into fracture is the viscoelastic work W_v (stored + dissipated), the friction work and the penalty energy,
all booked separately by the ledger.

Decisions are global: the energies are reduced over ranks and every rank moves the same front, so owned and
ghost dofs agree.
"""

from __future__ import annotations

import math

import dolfinx.fem
import numpy as np

from liverfx import _compat

J_M2_TO_N_MM = 1e-3  # 1 J/m^2 = 1 N/m = 1e-3 N/mm
#: decimals (of a mm) to which the path's vertex heights are rounded into stations
STATION_DECIMALS = 9
#: how close (mm) a reference height must be to a station to be at it: the stations' rounding; the nearest other
#: node is micrometres away at the least
STATION_TOLERANCE_MM = 10.0 ** -STATION_DECIMALS


class CrackPath:
    """Node-release crack on facet group ``group`` (a straight line x = const, running in -y from the front).

    ``component`` is the held displacement component (0: normal to a vertical line). ``area_per_length_mm`` is
    the crack area per mm of crack length for the *whole* body (thickness, or pi d); ``symmetry_factor`` how many
    copies of the modelled body make the whole one (2 for a half slab).
    """

    def __init__(self, problem, group: str, *, toughness_J_m2: float, area_per_length_mm: float,
                 component: int = 0, symmetry_factor: float = 1.0, start_y_mm: float | None = None,
                 increment_mm: float | None = None, precut_mm: float = 0.0):
        if not (np.isfinite(toughness_J_m2) and toughness_J_m2 >= 0):
            raise ValueError(f"crack: toughness_J_m2 must be >= 0, got {float(toughness_J_m2)}")
        if not (np.isfinite(area_per_length_mm) and area_per_length_mm > 0):
            raise ValueError(f"crack: area_per_length_mm must be positive, got {float(area_per_length_mm)}")
        self.problem, self.group, self.component = problem, group, component
        self.toughness_J_m2 = float(toughness_J_m2)
        self.area_per_length_mm = float(area_per_length_mm)
        self.symmetry_factor = float(symmetry_factor)
        mesh = problem.mesh
        fdim = mesh.topology.dim - 1
        facets = problem.tagged.facets(group)
        self._sub = problem.displacement_space.sub(component)
        collapsed, _ = self._sub.collapse()
        parent, child = dolfinx.fem.locate_dofs_topological((self._sub, collapsed), fdim, facets)
        self._parent_dofs, self._collapsed_dofs = np.asarray(parent), np.asarray(child)
        self._dof_y = collapsed.tabulate_dof_coordinates()[self._collapsed_dofs, 1]
        self._zero = dolfinx.fem.Function(collapsed)
        #: 1 on the released dofs of the path, 0 elsewhere (contact uses it to confine shaft friction to the faces)
        self.released_indicator = dolfinx.fem.Function(collapsed, name="released")

        vertex_space = _compat.function_space(mesh, "Lagrange", 1)
        vertex_dofs = dolfinx.fem.locate_dofs_topological(vertex_space, fdim, facets)
        local_y = vertex_space.tabulate_dof_coordinates()[vertex_dofs, 1]
        all_y = np.concatenate(mesh.comm.allgather(local_y))
        if all_y.size < 2:
            raise ValueError(f"crack: facet group {group!r} has fewer than two vertices")
        #: x of the crack's line (mm), for pictures
        self.line_x_mm = float(np.round(np.mean(np.concatenate(mesh.comm.allgather(
            vertex_space.tabulate_dof_coordinates()[vertex_dofs, 0]))), STATION_DECIMALS)) + 0.0  # + 0.0: no -0.0
        stations = np.unique(np.round(all_y, STATION_DECIMALS))[::-1]  # from the front (largest y) inwards
        if start_y_mm is not None:
            stations = stations[stations <= start_y_mm + STATION_TOLERANCE_MM]
        self.stations_y_mm = stations
        if increment_mm is not None and not (np.isfinite(increment_mm) and increment_mm > 0):
            raise ValueError(f"crack: increment_mm must be positive, got {increment_mm!r}")
        self.increment_mm = None if increment_mm is None else float(increment_mm)
        self.precut_mm = precut_mm
        self.front_index = self._token_front = self.precut_index
        #: the front's reference y as a Constant, for forms that treat held tissue apart (:meth:`held_line`)
        self.front_y_constant = dolfinx.fem.Constant(mesh, _compat.ScalarType(self.front_y_mm))
        self.bc = self._make_bc()
        self._update_indicator()
        problem.bcs.append(self.bc)
        self.surplus_Nmm = 0.0  # energy freed beyond the fracture energy spent (whole body)
        self.fracture_energy_Nmm = 0.0
        self.releases: list[dict] = []
        self._bc_lists = [problem.bcs]

    # -- geometry of the crack -------------------------------------------------------------------------------
    def opened_points_mm(self) -> np.ndarray:
        """Reference positions (x, y) of the stations from the crack's mouth to its front."""
        y = self.stations_y_mm[:self.front_index + 1]
        return np.column_stack([np.full(len(y), self.line_x_mm), y])

    @property
    def front_y_mm(self) -> float:
        return float(self.stations_y_mm[self.front_index])

    @property
    def crack_length_mm(self) -> float:
        return float(self.stations_y_mm[0] - self.front_y_mm)

    @property
    def precut_mm(self) -> float:
        """How far in from the surface the path is cut at the start (at no cost; :meth:`reset` cuts it again)."""
        return self._precut_mm

    @precut_mm.setter
    def precut_mm(self, value: float) -> None:
        if not (np.isfinite(value) and value >= 0):
            raise ValueError(f"crack: precut_mm must be >= 0, got {value!r}")
        self._precut_mm = float(value)

    @property
    def precut_index(self) -> int:
        """The station of the front at the start: the first at least ``precut_mm`` in, or the path's end."""
        inside = np.nonzero(self.stations_y_mm <= self.stations_y_mm[0] - self._precut_mm + STATION_TOLERANCE_MM)[0]
        return int(inside[0]) if inside.size else len(self.stations_y_mm) - 1

    @property
    def start_length_mm(self) -> float:
        """The crack's length at the start (:meth:`reset`): its pre-cut, ended on a station."""
        return float(self.stations_y_mm[0] - self.stations_y_mm[self.precut_index])

    @property
    def released_nodes(self) -> int:
        """Stations released by the crack's advance (the pre-cut ones not counted: 0 until the first rupture)."""
        return self.front_index - self.precut_index

    @property
    def exhausted(self) -> bool:
        return self.front_index >= len(self.stations_y_mm) - 1

    def _next_index(self) -> int:
        """Station of the front after the next release: the next vertex, or with ``increment_mm`` the first vertex
        at least that far inwards. A fixed physical increment makes the decision independent of the mesh: a
        single-node release costs J x h while the energy it frees under a sharp tip vanishes faster as h -> 0,
        so initiation (the peak force) would otherwise grow without bound under refinement."""
        if self.increment_mm is None:
            return self.front_index + 1
        target = self.front_y_mm - self.increment_mm + STATION_TOLERANCE_MM
        later = np.nonzero(self.stations_y_mm[self.front_index + 1:] <= target)[0]
        return self.front_index + 1 + int(later[0]) if later.size else len(self.stations_y_mm) - 1

    # -- the held condition ----------------------------------------------------------------------------------
    def _make_bc(self):
        held = self._dof_y <= self.front_y_mm + STATION_TOLERANCE_MM
        dofs = [self._parent_dofs[held], self._collapsed_dofs[held]]
        return dolfinx.fem.dirichletbc(self._zero, dofs, self._sub)

    def attach(self, bc_lists) -> None:
        """Lists of boundary conditions (the problem's, the solver's) in which the held condition is swapped."""
        self._bc_lists = list(bc_lists)

    def held_line(self):
        """The held part of the path for the contact (:class:`liverfx.contact.HeldLine`); it follows the front."""
        from liverfx.contact import HeldLine

        return HeldLine(self.line_x_mm, self.front_y_constant, STATION_TOLERANCE_MM)

    def _update_indicator(self) -> None:
        self.front_y_constant.value = self.front_y_mm
        values = self.released_indicator.x.array
        values[:] = 0.0
        values[self._collapsed_dofs[self._dof_y > self.front_y_mm + STATION_TOLERANCE_MM]] = 1.0

    def reset(self) -> None:
        """The crack as it starts: cut to ``precut_mm`` (every path dof held when 0), no releases, no energy
        booked."""
        self.front_index = self._token_front = self.precut_index
        self._swap(self._make_bc())
        self.surplus_Nmm = 0.0
        self.fracture_energy_Nmm = 0.0
        self.releases = []

    def checkpoint_state(self) -> dict:
        """Where the crack is and what it cost (JSON), for :meth:`restore_checkpoint_state`."""
        return {"front_index": int(self.front_index), "surplus_Nmm": float(self.surplus_Nmm),
                "fracture_energy_Nmm": float(self.fracture_energy_Nmm), "releases": list(self.releases)}

    def restore_checkpoint_state(self, state: dict) -> None:
        """The crack of :meth:`checkpoint_state`: its front (the held condition rebuilt) and its books."""
        front = int(state["front_index"])
        if not self.precut_index <= front < len(self.stations_y_mm):
            raise ValueError(f"crack: front_index = {front} is outside this path's stations {self.precut_index} "
                             f"(its pre-cut end) to {len(self.stations_y_mm) - 1} (another mesh, crack path or "
                             "pre-cut)")
        self.front_index = self._token_front = front
        self._swap(self._make_bc())
        self.surplus_Nmm = float(state["surplus_Nmm"])
        self.fracture_energy_Nmm = float(state["fracture_energy_Nmm"])
        self.releases = [dict(r) for r in state["releases"]]

    def _swap(self, new_bc) -> None:
        for bcs in self._bc_lists:
            for i, bc in enumerate(bcs):
                if bc is self.bc:
                    bcs[i] = new_bc
        self.bc = new_bc
        self._update_indicator()

    def release_next(self):
        """Move the front to the next station (:meth:`_next_index`); returns a token for :meth:`undo`."""
        if self.exhausted:
            raise RuntimeError("crack: every node of the path is already released")
        token = (self.front_index, self.bc)
        self.front_index = self._next_index()
        self._token_front = token[0]
        self._swap(self._make_bc())
        return token

    def dofs_released_since(self, token) -> np.ndarray:
        """Local parent-space dofs (owned and ghost) held at ``token`` and free now."""
        old_front = float(self.stations_y_mm[token[0]])
        tolerance = STATION_TOLERANCE_MM
        freed = (self._dof_y > self.front_y_mm + tolerance) & (self._dof_y <= old_front + tolerance)
        return self._parent_dofs[freed]

    def undo(self, token) -> None:
        self.front_index, bc = token
        self._swap(bc)

    # -- the decision ----------------------------------------------------------------------------------------
    def cost_Nmm(self, length_mm: float) -> float:
        """J x the area ``length_mm`` of crack adds (whole body)."""
        return self.toughness_J_m2 * J_M2_TO_N_MM * (length_mm * self.area_per_length_mm)

    @property
    def cost_per_length_N(self) -> float:
        """J x the crack area per mm of crack (whole body): the push at which a cutting tip cuts
        (ContactInsertion with CrackSpec.tip_cuts)."""
        return self.cost_Nmm(1.0)

    def trial_cost_Nmm(self) -> float:
        """J x the area added by the release just tried (the front has moved to the next station)."""
        return self.cost_Nmm(float(self.stations_y_mm[self._token_front]) - self.front_y_mm)

    def cost_of_next_Nmm(self) -> float:
        """J x the area releasing the next node would add (whole body)."""
        return self.cost_Nmm(self.front_y_mm - float(self.stations_y_mm[self._next_index()]))

    def decide(self, freed_energy_Nmm: float) -> tuple[bool, float, float]:
        """(accept, available, cost) for the trial release that freed ``freed_energy_Nmm`` (whole body)."""
        available = self.surplus_Nmm + freed_energy_Nmm
        cost = self.trial_cost_Nmm()
        return available >= cost, available, cost

    def record(self, *, freed: float, available: float, cost: float, time_s: float, depth_mm: float,
               path_substeps: int, cut_push_N: float | None = None) -> None:
        """Book an accepted release, whose freed energy was integrated over ``path_substeps``. With
        ``cut_push_N`` it is a cut, decided by the tip's push on the held front (that push, N; ContactInsertion
        with CrackSpec.tip_cuts): it may free less than it costs, and no deficit is carried to the next release
        (what that leaves unpaid: docs/theory.md, section 5, "What a cut dissipates")."""
        cut = cut_push_N is not None
        self.surplus_Nmm = max(available - cost, 0.0) if cut else available - cost
        self.fracture_energy_Nmm += cost
        self.releases.append({"time_s": time_s, "depth_mm": depth_mm, "front_y_mm": self.front_y_mm,
                              "freed_Nmm": freed, "cost_Nmm": cost, "surplus_Nmm": self.surplus_Nmm,
                              "path_substeps": int(path_substeps), "cut_push_N": cut_push_N})


# -- the axisymmetric regularisation -------------------------------------------------------------------------

#: l^2 - 1 below which channel_opening_energy_N takes the energy's leading-order (neo-Hookean) form: its relative
#: error there is O(l^2 - 1), on a part of the integral that is itself O(l^2 - 1) of the whole.
FAR_FIELD_STRAIN = 1e-5


def channel_opening_energy_N(law, channel_radius_mm: float, needle_radius_mm: float) -> float:
    """Strain energy per mm of crack (N mm / mm = N) stored by opening a channel of radius r0 to the needle radius
    R in an infinite incompressible block (plane strain, the closed form of cavity expansion): a material ring of
    reference radius rho goes to r = sqrt(rho^2 + R^2 - r0^2), with hoop stretch l = r / rho, and

        E = int_r0^oo W(l, 1/l, 1) 2 pi rho d rho,     I1 = I2 = l^2 + 1/l^2 + 1.

    This is the price of the axisymmetric crack model: a needle's crack in the real tissue does not open a
    cylinder by stretching it (Gokgol's crack area is pi d per mm, the circumference), so E is energy the model
    stores and the tissue does not. E grows like ln(R/r0) for the terms linear in the invariants and like
    (R/r0)^2 for the quadratic ones (C20, C11, C02). ``law`` is any liverfx law with an ``isochoric_energy`` (a
    viscous law's elastic base is used: its instantaneous moduli)."""
    from scipy.integrate import quad

    base = law.instantaneous
    if not hasattr(base, "isochoric_energy"):
        raise ValueError(f"channel_opening_energy_N: {type(base).__name__} has no isochoric_energy(I1b, I2b)")
    r0, R = float(channel_radius_mm), float(needle_radius_mm)
    if not (0.0 < r0 <= R):
        raise ValueError(f"channel_opening_energy_N: need 0 < channel_radius_mm <= needle_radius_mm, "
                         f"got {channel_radius_mm!r} and {needle_radius_mm!r}")
    opened = R * R - r0 * r0

    def density(s):  # substitution rho = r0 / s maps (r0, oo) onto (0, 1]: the tail ~ 1/rho^3 is integrable
        rho = r0 / s
        stretch2 = 1.0 + opened / (rho * rho)
        invariant = stretch2 + 1.0 / stretch2 + 1.0
        return float(base.isochoric_energy(invariant, invariant)) * 2.0 * np.pi * rho * r0 / (s * s)

    # Far out (s -> 0) I - 3 ~ (l^2 - 1)^2 falls below the round-off of I against 3, and that noise times the 1/s^3
    # weight swamps quad; there W = mu/2 (l^2 - 1)^2 to O(l^2 - 1), whose integral over s < s_far is
    # pi mu (R^2 - r0^2)^2 s_far^2 / (2 r0^2). s_far is where l^2 - 1 = FAR_FIELD_STRAIN.
    if opened == 0.0:
        return 0.0
    s_far = min(1.0, r0 * math.sqrt(FAR_FIELD_STRAIN / opened))
    far = math.pi * base.shear_modulus_MPa * opened ** 2 * s_far ** 2 / (2.0 * r0 * r0)
    near, _ = quad(density, s_far, 1.0, limit=200, epsabs=0.0, epsrel=1e-10)
    energy = near + far
    return float(energy)


def channel_radius_for_energy_fraction_mm(law, needle_diameter_mm: float, toughness_J_m2: float,
                                          fraction: float = 0.1) -> float:
    """The channel radius r0 at which opening the channel stores ``fraction`` of the fracture energy, i.e.
    channel_opening_energy_N(r0, R) = fraction x J pi d (the channel energy only falls as r0 grows). Any smaller
    r0 lets the model's own artefact take a larger share of the work the tool does per mm of penetration."""
    from scipy.optimize import brentq

    if not (0.0 < fraction < 1.0):
        raise ValueError(f"channel_radius_for_energy_fraction_mm: fraction must be in (0, 1), got {fraction!r}")
    if not (toughness_J_m2 > 0 and needle_diameter_mm > 0):
        raise ValueError("channel_radius_for_energy_fraction_mm: needle_diameter_mm and toughness_J_m2 must be "
                         f"positive, got {needle_diameter_mm!r} and {toughness_J_m2!r}")
    R = 0.5 * float(needle_diameter_mm)
    target = fraction * toughness_J_m2 * J_M2_TO_N_MM * np.pi * needle_diameter_mm
    return float(brentq(lambda r0: channel_opening_energy_N(law, r0, R) - target, 1e-6 * R, R * (1 - 1e-12),
                        xtol=1e-9 * R))
