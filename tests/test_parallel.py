"""The same numbers serially and on all ranks (1e-10 relative): each rank solves alone on COMM_SELF as well as
together on COMM_WORLD. Under ``mpirun -n 2`` this compares a 2-rank run with a serial one; serially it only
checks that the two calls agree."""

import numpy as np
import pytest
from mpi4py import MPI

from liverfx.geometry import rectangle
from liverfx.materials.presets import preset
from liverfx.problem import SolidProblem
from liverfx.solve.stepper import Stepper


def viscous_punch_history(comm, law_name):
    law = preset(law_name)
    tagged = rectangle(0.0, 0.0, 10.0, 10.0, 1.5, comm=comm)
    mode = "axisymmetric" if law_name.startswith("gokgol") else "plane_stress"
    problem = SolidProblem(tagged, mode, law, degree=2, thickness_mm=20.0)
    problem.fix("left", 0)
    problem.fix("bottom", 0)
    problem.fix("bottom", 1)
    profile = problem.prescribe("top", 1)

    def loads(t):
        profile.interpolate(lambda x: -1.5 * min(t, 1.0) * np.exp(-(x[0] / 3.0) ** 2))

    stepper = Stepper(problem, update_loads=loads)
    forces = []
    for t in (0.25, 0.5, 0.75, 1.0, 2.0, 4.0):
        stepper.step_to(t)
        forces.append(problem.reaction_force_N("top", 1))
    return np.array(forces)


@pytest.mark.parametrize("law_name", ["gokgol2012.animal1", "kobayashi2009.table1b"])
def test_parallel_run_reproduces_serial_run(law_name):
    together = viscous_punch_history(MPI.COMM_WORLD, law_name)
    alone = viscous_punch_history(MPI.COMM_SELF, law_name)
    assert np.all(np.abs(together) > 0)
    assert np.max(np.abs(together - alone) / np.abs(alone)) < 1e-10
    assert abs(together[-1]) < abs(together[3])  # it relaxes during the hold: the history is in play
