"""[fracture] precut_mm: a needle path cut before the insertion (free from the start, at no cost)."""

import numpy as np
import pytest
from mpi4py import MPI

from liverfx.model import Model
from test_model import assert_same
from test_shaft_friction import RAMP_END_S, needle

#: test_shaft_friction's block is 12 mm high: its crack path runs from the surface to the base.
PATH_MM = 12.0


@pytest.fixture(scope="module")
def runs():
    return {precut: Model(needle(**{"fracture.precut_mm": precut})).evaluate() for precut in (0.0, 2.0, 20.0)}


def test_a_path_cut_through_frees_the_whole_path_and_the_needle_punctures_nothing(runs):
    cut, intact = runs[20.0], runs[0.0]
    assert np.all(cut.crack_length_mm == PATH_MM)
    assert np.all(cut.column("released_nodes") == 0)
    assert np.all(cut.column("fracture_energy_Nmm") == 0.0)
    advancing = cut.time_s <= RAMP_END_S
    assert np.all(np.diff(cut.force_N[advancing]) > 0)  # no rupture: the force climbs while the needle advances
    # the intact tissue ruptures (its force drops) and resists far more before it does
    assert np.max(intact.column("released_nodes")) > 0
    assert np.max(cut.force_N) < 0.5 * np.max(intact.force_N)


def test_a_partly_cut_path_counts_and_costs_only_what_the_needle_cuts_beyond_it(runs):
    partly, intact = runs[2.0], runs[0.0]
    assert partly.crack_length_mm[0] == pytest.approx(2.0)
    assert partly.column("released_nodes")[0] == 0 and partly.column("fracture_energy_Nmm")[0] == 0.0
    released = partly.column("released_nodes") > 0
    assert released.any()
    # every release is booked at J x (pi d) x the length cut beyond the pre-cut part
    toughness_N_mm, circumference_mm = 3.0e-3, np.pi * 2.0
    beyond = partly.crack_length_mm[released] - partly.crack_length_mm[0]
    assert np.allclose(partly.column("fracture_energy_Nmm")[released], toughness_N_mm * circumference_mm * beyond)
    # the tip meets intact tissue 2 mm later, so the first rupture comes later than in the intact path
    first = lambda history: history.time_s[np.argmax(history.column("released_nodes") > 0)]  # noqa: E731
    assert first(partly) > first(intact)


def test_the_model_cuts_the_path_again_at_every_evaluation(runs):
    """Bit for bit with itself and with another model of the same scenario serially; on several ranks to MUMPS's
    parallel round-off (not reproducible to the last bit even within one model: measured 9e-15 relative in one of
    six repeats) and, for another model, to that of its own partition."""
    model = Model(needle(**{"fracture.precut_mm": 2.0}))
    again = [model.evaluate() for _ in range(2)]
    assert_same(again[0].force_N, again[1].force_N, MPI.COMM_WORLD)
    assert np.array_equal(again[1].crack_length_mm, runs[2.0].crack_length_mm)
    if MPI.COMM_WORLD.size == 1:
        assert np.array_equal(again[1].force_N, runs[2.0].force_N)
    else:
        np.testing.assert_allclose(again[1].force_N, runs[2.0].force_N, rtol=1e-6)
