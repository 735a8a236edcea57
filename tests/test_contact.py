"""Penalty contact and friction against closed forms, and the energy ledger on a rigid-plate compression."""

import numpy as np
import pytest
from mpi4py import MPI

from liverfx.contact import KarnoppShaftFriction, RigidToolContact
from liverfx.energy import EnergyLedger
from liverfx.geometry.shapes import rectangle
from liverfx.materials.hyperelastic import LinearElastic, NeoHookean
from liverfx.problem import SolidProblem
from liverfx.solve.snes import SolverDivergedError
from liverfx.solve.stepper import Stepper


class FlatPlate:
    """A rigid half-plane y >= tip_y (its face at tip_y, outward normal -y): exact signed distance."""

    def shape_numbers(self):
        return {}

    def signed_distance(self, x, y, tip_y, ops, numbers=None):
        return tip_y - y, 0.0 * x, 0.0 * x - 1.0


def compressed_block(comm, law, penalty, friction=0.0, fix_bottom_x=False, slip_regularisation_mm=1e-4,
                     penalty_smoothing_mm=0.0, degree=2, **augmentation):
    tagged = rectangle(0.0, 0.0, 10.0, 10.0, 2.0, comm=comm, structured_cells=(4, 4))
    problem = SolidProblem(tagged, "plane_strain", law, thickness_mm=2.0, degree=degree)
    problem.fix("bottom", 1)
    problem.fix("bottom" if fix_bottom_x else "left", 0)
    contact = RigidToolContact(problem, FlatPlate(), ["top"], penalty_N_mm3=penalty,
                               friction_coefficient=friction, slip_regularisation_mm=slip_regularisation_mm,
                               tip_y_mm=10.0, penalty_smoothing_mm=penalty_smoothing_mm, **augmentation)
    return problem, contact


def largest(comm, values) -> float:
    """The largest magnitude over all ranks (a rank may hold no contact node)."""
    return comm.allreduce(float(np.max(np.abs(values), initial=0.0)), op=MPI.MAX)


def augmented_stepper(problem, contact, max_augmentations=50, **options):
    return Stepper(problem, states=[contact], augmented=[contact], max_augmentations=max_augmentations, **options)


def test_frictionless_plate_matches_uniaxial_plane_strain_and_penetration_falls_with_penalty(comm):
    E, nu, depth = 5000.0, 0.3, 0.05  # Pa, -, mm (small strain: linear elastic)
    law = LinearElastic(E_Pa=E, poisson=nu)
    modulus = E * 1e-6 / (1.0 - nu ** 2)  # plane strain, laterally free
    penetrations = []
    for penalty in (1e-2, 1e-1, 1.0):
        problem, contact = compressed_block(comm, law, penalty)
        contact.move_to([0.0, -depth])
        Stepper(problem).step_to(1.0)
        # Springs in series: the block (modulus/height per area) and the penalty kappa.
        stress = depth / (10.0 / modulus + 1.0 / penalty)
        force = -contact.force_on_body_N()[1]
        assert force == pytest.approx(stress * 10.0 * 2.0, rel=1e-8)
        assert contact.normal_force_N() == pytest.approx(force, rel=1e-10)
        penetrations.append(contact.max_penetration_mm())
        assert penetrations[-1] == pytest.approx(stress / penalty, rel=1e-8)
    assert penetrations[0] > 5 * penetrations[1] > 25 * penetrations[2]


def test_sliding_plate_recovers_mu_times_normal_force(comm):
    law = LinearElastic(E_Pa=5000.0, poisson=0.3)
    mu = 0.8
    problem, contact = compressed_block(comm, law, 1.0, friction=mu, fix_bottom_x=True,
                                        slip_regularisation_mm=1e-2)
    # Press during 0 < t < 1, then slide 0.5 mm per unit time; the tool follows time so cut-backs can help.
    path = lambda t: [0.5 * max(t - 1.0, 0.0), -0.1 * min(t, 1.0)]  # noqa: E731
    stepper = Stepper(problem, update_loads=lambda t: contact.move_to(path(t)), states=[contact])
    for t in np.arange(1.0, 5.0):  # slide well past the stick range (elastic shear of the block)
        stepper.step_to(float(t))
    fx, fy = contact.force_on_body_N()
    # The plate drags the body along +x; friction on the body points along the plate's motion.
    assert fx > 0
    assert fx == pytest.approx(mu * contact.normal_force_N(), rel=1e-3)
    assert -fy == pytest.approx(contact.normal_force_N(), rel=1e-6)


def test_energy_ledger_closes_for_a_neo_hookean_compression(comm):
    law = NeoHookean(shear_modulus_Pa=1700.0, bulk_modulus_Pa=170000.0)
    problem, contact = compressed_block(comm, law, 0.05)
    ledger = EnergyLedger(problem, contact=contact, tool_force_N=lambda: -contact.force_on_body_N()[1],
                          tool_depth_mm=lambda: -float(contact.offset_mm.value[1]))
    stepper = Stepper(problem, on_commit=[ledger.commit], states=[contact])
    depths = np.linspace(0.0, 2.0, 11)[1:]  # 20 % compression: finite strain
    for k, d in enumerate(depths, start=1):
        contact.move_to([0.0, -d])
        stepper.step_to(float(k))
    t = ledger.totals
    assert t.tool_work_Nmm > 0
    assert abs(t.balance_error_Nmm) < 1e-3 * t.tool_work_Nmm
    stored = problem.integrate(law.strain_energy(problem.H))
    assert t.internal_work_Nmm == pytest.approx(stored, rel=2e-3)  # trapezoidal stress power vs W(F)
    assert t.penalty_energy_Nmm > 0 and t.constraint_work_Nmm == pytest.approx(0.0, abs=1e-9 * t.tool_work_Nmm)


def test_contact_rejects_bad_parameters(comm):
    tagged = rectangle(0.0, 0.0, 1.0, 1.0, 0.5, comm=comm, structured_cells=(2, 2))
    problem = SolidProblem(tagged, "plane_strain", LinearElastic(E_Pa=1.0, poisson=0.3), degree=1)
    with pytest.raises(ValueError, match="penalty_N_mm3"):
        RigidToolContact(problem, FlatPlate(), ["top"], penalty_N_mm3=0.0)
    with pytest.raises(ValueError, match="friction_coefficient"):
        RigidToolContact(problem, FlatPlate(), ["top"], penalty_N_mm3=1.0, friction_coefficient=-0.1)


def test_karnopp_law_pieces():
    law = KarnoppShaftFriction(C_n_N_mm=-0.01, b_n_Ns_mm2=-1e-4, C_p_N_mm=0.01, b_p_Ns_mm2=2e-4,
                               D_n_N_mm=-0.018, D_p_N_mm=0.018, half_band_mm_s=0.005)
    assert law.per_length_N_mm(10.0) == pytest.approx(0.01 + 2e-3)
    assert law.per_length_N_mm(-10.0) == pytest.approx(-0.01 - 1e-3)  # opposes withdrawal, grows with speed
    assert law.per_length_N_mm(0.001, applied_N_mm=0.05) == pytest.approx(0.018)  # stick band saturates at D_p
    assert law.per_length_N_mm(-0.001, applied_N_mm=-0.01) == pytest.approx(-0.01)  # balances F_a
    assert law.force_N(10.0, 20.0) == pytest.approx(20.0 * 0.012)
    with pytest.raises(ValueError, match="half_band_mm_s"):
        KarnoppShaftFriction(C_n_N_mm=0, b_n_Ns_mm2=0, C_p_N_mm=0, b_p_Ns_mm2=0, D_n_N_mm=0, D_p_N_mm=0,
                             half_band_mm_s=0.0)


def test_energy_ledger_closes_with_sliding_friction(comm):
    law = LinearElastic(E_Pa=5000.0, poisson=0.3)
    problem, contact = compressed_block(comm, law, 1.0, friction=0.8, fix_bottom_x=True,
                                        slip_regularisation_mm=1e-2)
    path = lambda t: [0.5 * max(t - 1.0, 0.0), -0.1 * min(t, 1.0)]  # noqa: E731
    # The tool works in x (sliding) and y (pressing), so its work is summed here from the resultant; the ledger
    # gets no tool force and its balance reduces to internal + penalty + friction.
    ledger = EnergyLedger(problem, contact=contact)
    stepper = Stepper(problem, update_loads=lambda t: contact.move_to(path(t)), on_commit=[ledger.commit],
                      states=[contact])
    work = 0.0
    force_prev, offset_prev = np.zeros(2), np.array(path(0.0))
    for t in np.linspace(0.125, 4.0, 32):
        stepper.step_to(float(t))
        force, offset = contact.force_on_body_N(), np.array(path(float(t)))
        work += 0.5 * np.dot(force + force_prev, offset - offset_prev)  # the tool's force on the body x its motion
        force_prev, offset_prev = force, offset
    t = ledger.totals
    assert t.friction_work_Nmm > 0.5 * work  # sliding dominates the work
    assert work == pytest.approx(t.internal_work_Nmm + t.penalty_energy_Nmm + t.friction_work_Nmm, rel=1e-2)


def test_smoothed_penalty_shifts_the_penetration_by_half_the_smoothing_length(comm):
    E, nu, depth, penalty, delta = 5000.0, 0.3, 0.05, 0.01, 0.002
    law = LinearElastic(E_Pa=E, poisson=nu)
    block = E * 1e-6 / (1.0 - nu ** 2) / 10.0  # N/mm^3: stress per mm of block compression
    problem, contact = compressed_block(comm, law, penalty, penalty_smoothing_mm=delta)
    contact.move_to([0.0, -depth])
    Stepper(problem).step_to(1.0)
    # Beyond delta the pressure is kappa (a - delta / 2); the block carries block * (depth - a).
    a = (block * depth + penalty * delta / 2) / (block + penalty)
    assert a > delta
    assert contact.max_penetration_mm() == pytest.approx(a, rel=1e-8)
    assert -contact.force_on_body_N()[1] == pytest.approx(block * (depth - a) * 10.0 * 2.0, rel=1e-8)
    energy = penalty * (a ** 2 / 2 - delta * a / 2 + delta ** 2 / 6) * 10.0 * 2.0
    assert contact.penalty_energy_Nmm() == pytest.approx(energy, rel=1e-8)


# -- augmented Lagrangian -----------------------------------------------------------------------------------------
E_PLATE_PA, NU_PLATE, DEPTH_PLATE_MM = 5000.0, 0.3, 0.05
#: N per mm of plate travel of the rigid-contact block (plane strain, laterally free, 10 mm wide and high, 2 thick)
PLATE_STIFFNESS_N_MM = E_PLATE_PA * 1e-6 / (1.0 - NU_PLATE ** 2) / 10.0 * 10.0 * 2.0


@pytest.mark.parametrize("penalty", [1e-2, 1e-1])
@pytest.mark.parametrize("degree", [1, 2])
def test_augmented_plate_gives_the_rigid_contact_force_to_its_tolerance_whatever_the_penalty(comm, penalty, degree):
    law = LinearElastic(E_Pa=E_PLATE_PA, poisson=NU_PLATE)
    tolerance = 1e-5
    problem, contact = compressed_block(comm, law, penalty, degree=degree, augmented=True,
                                        penetration_tolerance_mm=tolerance)
    contact.move_to([0.0, -DEPTH_PLATE_MM])
    stepper = augmented_stepper(problem, contact)
    stepper.step_to(1.0)
    force = -contact.force_on_body_N()[1]
    # the pure penalty gives the springs in series, 5 % (penalty 1e-2) or 0.5 % below the rigid contact's force
    assert force == pytest.approx(PLATE_STIFFNESS_N_MM * DEPTH_PLATE_MM, rel=tolerance / DEPTH_PLATE_MM)
    assert force < PLATE_STIFFNESS_N_MM * DEPTH_PLATE_MM
    assert 0.0 < contact.max_penetration_mm() <= tolerance
    assert contact.augmentation_needed() is None
    assert stepper.augmentations_done >= 1
    # Uzawa's penetration falls by kappa_block / (kappa_block + kappa) per update: a stiffer penalty needs fewer
    assert stepper.augmentations_done <= (6 if penalty == 1e-2 else 3)


def test_augmented_contact_lets_go_of_a_plate_that_moves_away(comm):
    """The multiplier of the pressed state pushes at the first solve after the plate has left; the updates take
    it back to zero, so no pressure acts across the open gap."""
    law = LinearElastic(E_Pa=E_PLATE_PA, poisson=NU_PLATE)
    problem, contact = compressed_block(comm, law, 1e-2, augmented=True, penetration_tolerance_mm=1e-6)
    stepper = augmented_stepper(problem, contact, update_loads=lambda t: contact.move_to(
        [0.0, -DEPTH_PLATE_MM if t <= 1.0 else 0.02]))
    stepper.step_to(1.0)
    pressed = largest(comm, contact.multiplier.x.array)
    assert pressed > 0.0
    stepper.step_to(2.0)
    assert largest(comm, contact.multiplier.x.array) < 1e-6 * pressed
    assert abs(contact.force_on_body_N()[1]) < 1e-6 * PLATE_STIFFNESS_N_MM * DEPTH_PLATE_MM
    assert largest(comm, problem.unknown.x.array) < 1e-6


def test_a_rejected_trial_takes_the_multiplier_back_to_its_committed_values(comm):
    law = LinearElastic(E_Pa=E_PLATE_PA, poisson=NU_PLATE)
    problem, contact = compressed_block(comm, law, 1e-2, augmented=True, penetration_tolerance_mm=1e-6)
    depth = {"mm": DEPTH_PLATE_MM}
    stepper = augmented_stepper(problem, contact, update_loads=lambda t: contact.move_to([0.0, -depth["mm"]]))
    stepper.step_to(1.0)
    committed = contact.multiplier.x.array.copy()
    snapshot = stepper.snapshot()
    depth["mm"] = 2 * DEPTH_PLATE_MM
    stepper.attempt(1.0, 0.5)
    assert largest(comm, contact.multiplier.x.array) > 1.5 * largest(comm, committed)
    stepper.reject(snapshot)
    assert comm.allreduce(np.array_equal(contact.multiplier.x.array, committed), op=MPI.LAND)


def test_a_solve_that_cannot_reach_the_tolerance_fails_and_leaves_the_multiplier_as_it_was(comm):
    law = LinearElastic(E_Pa=E_PLATE_PA, poisson=NU_PLATE)
    problem, contact = compressed_block(comm, law, 1e-2, augmented=True, penetration_tolerance_mm=1e-9)
    contact.move_to([0.0, -DEPTH_PLATE_MM])
    stepper = augmented_stepper(problem, contact, max_augmentations=2)
    with pytest.raises(SolverDivergedError, match="after 2 augmentations") as raised:
        stepper.attempt(0.0, 1.0)
    # every solve converged: the message says what was refused, not that SNES failed (reason 0, residual nan)
    assert "SNES did not converge" not in str(raised.value)
    assert str(raised.value).endswith(f"(after {raised.value.iterations} Newton iteration(s))")
    assert largest(comm, contact.multiplier.x.array) == 0.0
    assert largest(comm, problem.unknown.x.array) == 0.0


def test_energy_ledger_closes_with_the_augmented_contact_and_the_penetration_takes_little_work(comm):
    law = NeoHookean(shear_modulus_Pa=1700.0, bulk_modulus_Pa=170000.0)
    tolerance = 1e-4
    problem, contact = compressed_block(comm, law, 0.05, augmented=True, penetration_tolerance_mm=tolerance)
    ledger = EnergyLedger(problem, contact=contact, tool_force_N=lambda: -contact.force_on_body_N()[1],
                          tool_depth_mm=lambda: -float(contact.offset_mm.value[1]))
    stepper = augmented_stepper(problem, contact, on_commit=[ledger.commit])
    for k, d in enumerate(np.linspace(0.0, 2.0, 11)[1:], start=1):
        contact.move_to([0.0, -d])
        stepper.step_to(float(k))
    t = ledger.totals
    assert abs(t.balance_error_Nmm) < 1e-3 * t.tool_work_Nmm
    stored = problem.integrate(law.strain_energy(problem.H))
    assert t.internal_work_Nmm == pytest.approx(stored, rel=2e-3)
    force = -contact.force_on_body_N()[1]
    # the work on the penetration is at most the force over the tolerance (either sign: Uzawa leaves pressure
    # within the tolerance across a gap as well as penetration)
    assert abs(t.penalty_energy_Nmm) <= force * tolerance
    with pytest.raises(RuntimeError, match="no penalty energy"):
        contact.penalty_energy_Nmm()


def test_the_augmented_contact_refuses_what_it_cannot_do(comm):
    law = LinearElastic(E_Pa=E_PLATE_PA, poisson=NU_PLATE)
    with pytest.raises(ValueError, match="degree 1 or 2"):
        compressed_block(comm, law, 1e-2, degree=3, augmented=True)
    with pytest.raises(ValueError, match="penetration_tolerance_mm"):
        compressed_block(comm, law, 1e-2, augmented=True, penetration_tolerance_mm=0.0)
    problem, contact = compressed_block(comm, law, 1e-2, augmented=True)
    with pytest.raises(ValueError, match="max_augmentations"):
        Stepper(problem, states=[contact], augmented=[contact])


def test_friction_that_a_zero_mask_switches_off_leaves_the_tangent_symmetric(comm):
    """A frictional contact whose mask is 0 everywhere (no crack face released) has no friction in its form: its
    tangent is symmetric, and the stepper factorises it by Cholesky; a mask of 1 anywhere makes it LU's."""
    import dolfinx.fem

    from liverfx import _compat

    law = LinearElastic(E_Pa=5000.0, poisson=0.3)
    problem = SolidProblem(rectangle(0.0, 0.0, 10.0, 10.0, 2.0, comm=comm, structured_cells=(4, 4)),
                           "plane_strain", law, thickness_mm=2.0, degree=1)
    problem.fix("bottom", 1)
    problem.fix("left", 0)
    mask = dolfinx.fem.Function(_compat.function_space(problem.mesh, "Lagrange", 1))
    contact = RigidToolContact(problem, FlatPlate(), ["top"], penalty_N_mm3=1.0, friction_coefficient=0.5,
                               tip_y_mm=10.0, friction_mask=mask)
    stepper = Stepper(problem, states=[contact])
    contact.move_to([0.0, -0.05])
    stepper.step_to(1.0)
    assert contact.tangent_is_symmetric
    assert stepper.solver.snes.getKSP().getPC().getType() == "cholesky"
    if comm.rank == comm.size - 1:  # one rank's entry decides for all of them
        mask.x.array[-1] = 1.0
    assert not contact.tangent_is_symmetric
    stepper.step_to(2.0)
    assert stepper.solver.snes.getKSP().getPC().getType() == "lu"
    assert RigidToolContact(problem, FlatPlate(), ["top"], penalty_N_mm3=1.0, friction_coefficient=0.5,
                            tip_y_mm=10.0).tangent_is_symmetric is False


def test_held_tissue_on_a_crack_path_is_pushed_along_it_in_the_form_and_at_the_nodes(comm):
    """A needle's apex 0.2 mm below the corner of a block whose left edge is a crack path held below y = 10:
    the held nodes count their height above the apex as penetration (along the path), the others the needle's
    distance, and the augmented contact's nodal pressures (numpy) add up to its integral (UFL), so the
    multiplier updates see what the residual sees."""
    import dolfinx.fem

    from liverfx import _compat
    from liverfx.contact import HeldLine
    from liverfx.fracture import STATION_TOLERANCE_MM
    from liverfx.geometry.tools import Needle

    law = LinearElastic(E_Pa=5000.0, poisson=0.3)
    problem = SolidProblem(rectangle(0.0, 0.0, 10.0, 10.0, 2.0, comm=comm, structured_cells=(4, 4)),
                           "plane_strain", law, thickness_mm=2.0, degree=2)
    needle = Needle.gokgol(2.0)
    front = dolfinx.fem.Constant(problem.mesh, _compat.ScalarType(10.0))
    sums = {}
    for held_line in (None, HeldLine(0.0, front, STATION_TOLERANCE_MM)):
        contact = RigidToolContact(problem, needle, ["top", "left"], penalty_N_mm3=1.0, tip_y_mm=10.0,
                                   augmented=True, held_line=held_line)
        contact.move_to([0.0, -0.2])
        weights, pressure, gap = contact.nodal_pressure_and_gap()
        X = contact._node_coordinates[contact._multiplier_owned]
        on_path = np.abs(X[:, 0]) < 1e-9
        if held_line is not None:
            assert np.allclose(gap[on_path], (10.0 - 0.2) - X[on_path, 1])  # the corner 0.2 mm in, the rest below
        else:
            assert np.all(gap[on_path] > -0.2 * needle.half_angle_rad)  # the needle's distance: sin(6 deg) of it
        sums[held_line is not None] = (comm.allreduce(float(np.sum(weights * pressure)), op=MPI.SUM),
                                       contact.normal_force_N())
    for nodal, integral in sums.values():
        assert nodal == pytest.approx(integral, rel=1e-12)
    assert sums[True][0] > 5 * sums[False][0]  # pushed along the path, the corner takes the full 0.2 mm
