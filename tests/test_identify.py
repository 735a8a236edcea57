"""Inverse FE fits (liverfx.analysis.identify) on synthetic records: the forward model plus noise of a stated size."""

from pathlib import Path

import numpy as np
import pytest

import liverfx
from liverfx.analysis.data import DataError, Record
from liverfx.analysis.identify import fit, linearised_covariance
from liverfx.scenario import Scenario

DEMOS = Path(__file__).resolve().parents[1] / "demos"
MOONEY_RIVLIN = ("C10_Pa", "C01_Pa", "C20_Pa", "C11_Pa", "C02_Pa")


def punch(**changes) -> Scenario:
    """The shipped smooth punch on a coarse mesh: 6 mm in 12 steps."""
    return Scenario.from_toml(DEMOS / "mooney_rivlin_smooth_punch.toml").with_changes({
        "geometry.mesh_size_mm": 5.0, "geometry.refine_size_mm": 2.5, "loading.value": [0.0, 6.0],
        "loading.steps": 12, **changes})


def synthetic(scenario: Scenario, *, noise_N: float, tare_N: float, seed: int, steps: int = 48) -> Record:
    """The model at its true values on a finer time grid, plus the tare and Gaussian noise, from t = 0."""
    history = liverfx.prepare(scenario.with_changes({"loading.steps": steps})).evaluate()
    rng = np.random.default_rng(seed)
    time = np.concatenate([[0.0], history.time_s])
    force = np.concatenate([[0.0], history.force_N]) + tare_N + rng.normal(0.0, noise_N, time.size)
    return Record(f"synthetic-{seed}.csv", time, np.concatenate([[0.0], history.displacement_mm]), force)


@pytest.fixture(scope="module")
def punch_record():
    return synthetic(punch(), noise_N=1e-3, tare_N=0.01, seed=11)


def within(estimate, truth, sigmas=3.0) -> bool:
    return abs(estimate.value - truth) <= sigmas * estimate.stderr


def test_a_shear_coefficient_and_the_tare_are_recovered_within_three_standard_errors(punch_record):
    model = liverfx.prepare(punch())
    truth = model.values["material.C10_Pa"]
    model.set_parameters({"C10_Pa": 1.5 * truth})
    result = fit(model, punch_record, ["C10_Pa"])
    c10, tare = result.estimates["material.C10_Pa"], result.estimates["tare_N"]
    assert result.success and within(c10, truth) and within(tare, 0.01)
    assert 0 < c10.relative_stderr < 0.05 and c10.unit == "Pa" and c10.log_scaled is False  # C10 may be < 0
    assert result.r2 > 0.999 and result.rmse == pytest.approx(1e-3, rel=0.4)
    assert result.warnings == []
    assert model.values["material.C10_Pa"] == c10.value  # the model is left at the fit
    band = result.records[0]
    assert np.all(band.prediction_half_width > band.confidence_half_width)
    # the data fall inside the 95 % prediction band about as often as they should
    inside = np.abs(band.residual) <= band.prediction_half_width
    assert inside.mean() >= 0.75


@pytest.mark.slow
@pytest.mark.serial  # a 60 s fit; the onset on 2 ranks: test_model's test_a_record_that_starts_in_the_air_is_the_same_history_later
def test_a_record_that_starts_in_the_air_gives_its_contact_onset():
    """The robot travels 0.8 mm before the punch meets the tissue: the record (48 samples of the programmed
    displacement, 1 mN noise, a 10 mN tare) gives back the onset, C10 and the tare, each within three standard
    errors, from an onset guessed at 0.4 mm. The model's steps (0.25 mm) must resolve the onset's elbow: on 12
    steps (0.5 mm) only one of them falls before it, and the fit slid along the onset-tare-C10 valley to onset 0.
    Holding the onset at 0 instead fits three times worse."""
    scenario = punch(**{"loading.steps": 24})
    truth = liverfx.prepare(scenario.with_changes({"loading.steps": 48, "loading.onset_mm": 0.8})).evaluate()
    rng = np.random.default_rng(21)
    time = np.concatenate([[0.0], truth.time_s])
    force = np.concatenate([[0.0], truth.force_N]) + 0.01 + rng.normal(0.0, 1e-3, time.size)
    record = Record("in-the-air.csv", time, scenario.loading.value_at(time), force)
    model = liverfx.prepare(scenario)
    c10 = model.values["material.C10_Pa"]
    model.set_parameters({"onset_mm": 0.4, "C10_Pa": 1.25 * c10})
    result = fit(model, record, ["onset_mm", "C10_Pa"])
    assert within(result.estimates["loading.onset_mm"], 0.8), result.report()
    assert within(result.estimates["material.C10_Pa"], c10), result.report()
    assert within(result.estimates["tare_N"], 0.01), result.report()
    assert result.estimates["loading.onset_mm"].stderr < 0.05
    model.set_parameters({"onset_mm": 0.0, "C10_Pa": c10})
    ignored = fit(model, record, ["C10_Pa"])
    assert ignored.rmse > 3 * result.rmse, (ignored.report(), result.report())


@pytest.mark.serial  # the fit on 2 ranks is covered by the shear and shared-start tests
def test_one_curve_cannot_tell_c10_from_c01_and_the_fit_says_so(punch_record):
    model = liverfx.prepare(punch())
    result = fit(model, punch_record, ["C10_Pa", "C01_Pa"], tare=0.01)
    assert any("C10_Pa and material.C01_Pa are correlated" in w for w in result.warnings), result.report()
    assert any(w.startswith("collinearity index") for w in result.warnings)
    # what the curve does determine, the initial shear modulus 2 (C10 + C01), is right
    total = result.value("material.C10_Pa") + result.value("material.C01_Pa")
    assert total == pytest.approx(417.31 + 417.09, rel=0.02)


@pytest.mark.serial
def test_gokgols_five_coefficients_from_one_curve_trigger_the_identifiability_warning(punch_record):
    """The warning is structural (the curve sees little more than 2 (C10 + C01)): a few iterations show it."""
    model = liverfx.prepare(punch())
    result = fit(model, punch_record, list(MOONEY_RIVLIN), tare=0.01, max_evaluations=8)
    text = result.report()
    assert "relative standard error" in text and "collinearity index" in text
    flagged = {name for name in MOONEY_RIVLIN if any(f"material.{name}: relative standard error" in w
                                                     for w in result.warnings)}
    assert len(flagged) >= 3, text


@pytest.mark.serial
def test_a_joint_fit_weights_each_record_by_its_own_noise(punch_record):
    """Two records of one experiment, one ten times noisier: the joint fit sits near the good record's."""
    noisy = synthetic(punch(), noise_N=1e-2, tare_N=0.0, seed=12)
    models = [liverfx.prepare(punch()), liverfx.prepare(punch())]
    joint = fit(list(zip(models, [punch_record, noisy])), parameters=["C10_Pa"], tare=[0.01, 0.0])
    alone = fit(liverfx.prepare(punch()), punch_record, ["C10_Pa"], tare=0.01)
    assert joint.value("material.C10_Pa") == pytest.approx(alone.value("material.C10_Pa"), rel=0.02)
    assert joint.records[1].noise > 5 * joint.records[0].noise


@pytest.mark.serial  # the fit on 2 ranks is covered by the shear and shared-start tests
def test_prony_arm_recovered_from_a_ramp_and_hold():
    scenario = punch(**{"material.viscous": True, "loading.time_s": [0.0, 1.0, 6.0], "loading.value": [0.0, 4.0, 4.0],
                        "loading.steps": 12})
    record = synthetic(scenario, noise_N=5e-4, tare_N=0.0, seed=5)
    model = liverfx.prepare(scenario)
    truth = {"alpha[0]": model.values["material.prony.alpha[0]"], "tau_s[0]": model.values["material.prony.tau_s[0]"]}
    model.set_parameters({"alpha[0]": 0.8 * truth["alpha[0]"], "tau_s[0]": 1.6 * truth["tau_s[0]"]})
    result = fit(model, record, ["alpha[0]", "tau_s[0]"], tare=0.0)
    for name, value in truth.items():
        estimate = result.estimates[model.resolve(name)]
        assert estimate.log_scaled and within(estimate, value), result.report()


@pytest.mark.slow
@pytest.mark.serial  # a 70 s fit; the fit on 2 ranks: test_difference_runs_shared_over_ranks_give_the_single_rank_answer
def test_kobayashis_law_recovered_from_a_creep_record():
    """Kobayashi's in vitro creep (0.025 N/s to 0.45 N, held 30 s) on a coarse slab, 24 steps: E0, eps0, a_eps and
    k from the probe's displacement with 0.01 mm of noise (0.1 % of its 9.7 mm), from a start 15 % off, the
    tracking's zero held. Measured: every value within 1.1 standard errors (seeds 3 and 4); eps0 and a_eps
    correlate at +0.986, which the fit reports (the record sees the stiffening's combined effect)."""
    scenario = Scenario.from_toml(DEMOS / "kobayashi_in_vitro_creep.toml").with_changes({
        "geometry.mesh_size_mm": 10.0, "geometry.refine_size_mm": 4.0, "loading.steps": 24})
    model = liverfx.prepare(scenario)
    history = model.evaluate()
    rng = np.random.default_rng(3)
    time = np.concatenate([[0.0], history.time_s])
    displacement = np.concatenate([[0.0], history.displacement_mm]) + rng.normal(0.0, 0.01, time.size)
    record = Record("kobayashi-creep.csv", time, displacement, np.concatenate([[0.0], history.force_N]))
    names = ("E0_Pa", "eps0", "a_eps", "k")
    truth = {name: model.values[model.resolve(name)] for name in names}
    model.set_parameters({name: value * (0.85 if name in ("E0_Pa", "a_eps") else 1.15)
                          for name, value in truth.items()})
    result = fit(model, record, list(names), tare=0.0, differences="forward")
    assert model.response == "displacement_mm"
    for name, value in truth.items():
        assert within(result.estimates[model.resolve(name)], value), result.report()
    assert abs(result.value("material.E0_Pa") / truth["E0_Pa"] - 1.0) < 0.03, result.report()
    assert abs(result.value("material.k") / truth["k"] - 1.0) < 0.1, result.report()
    assert any("material.eps0 and material.a_eps are correlated" in w for w in result.warnings), result.report()


def _straight_line_fits(rng, n: int, phi: float, replicates: int):
    """Least-squares lines through AR(1) noise (lag-one correlation ``phi``): per replicate the slope's error, its
    covariance from :func:`linearised_covariance`, the plain s^2 (X^T X)^-1 and the method."""
    from scipy.signal import lfilter

    design = np.c_[np.ones(n), np.linspace(0.0, 1.0, n)]
    for _ in range(replicates):
        y = design @ [1.0, 2.0] + lfilter([1.0], [1.0, -phi], rng.normal(0.0, 1.0, n))
        coefficients, *_ = np.linalg.lstsq(design, y, rcond=None)
        residual = y - design @ coefficients
        covariance, method, *_ = linearised_covariance(residual, design)
        plain = residual @ residual / (n - 2) * np.linalg.inv(design.T @ design)
        yield coefficients[1] - 2.0, covariance, plain, method


def _coverage(fits, n: int) -> tuple[float, float, float, float]:
    """(coverage with the reported covariance, with the plain one, share of HAC methods, the most negative
    eigenvalue of reported - plain relative to the plain trace)."""
    from scipy.stats import t

    quantile = t.ppf(0.975, n - 2)
    rows = [(abs(e) <= quantile * np.sqrt(c[1, 1]), abs(e) <= quantile * np.sqrt(p[1, 1]), "HAC" in m,
             np.linalg.eigvalsh(c - p).min() / np.trace(p)) for e, c, p, m in fits]
    covered, plain, hac, excess = map(np.array, zip(*rows))
    return covered.mean(), plain.mean(), hac.mean(), excess.min()


def test_an_autocorrelated_residual_widens_the_intervals_and_never_narrows_them():
    """Measured with this seed: AR(1) 0.6 on 60 points covers 77 % (plain 68 %), and the uncorrected, unbounded
    sandwich was smaller than s^2 (X^T X)^-1 in some direction in 58 of 300 replicates; white noise covers 94 %."""
    rng = np.random.default_rng(7)
    covered, plain, hac, excess = _coverage(_straight_line_fits(rng, 60, 0.6, 300), 60)
    assert hac > 0.8
    assert covered > plain + 0.05
    assert excess > -1e-12, "the reported covariance must not be below s^2 (X^T X)^-1 in any direction"
    covered, plain, hac, excess = _coverage(_straight_line_fits(rng, 200, 0.0, 300), 200)
    assert hac < 0.1, "white noise should rarely be taken for autocorrelation"
    assert 0.9 <= covered <= 0.98


def test_bad_requests_are_refused_by_name(punch_record):
    model = liverfx.prepare(punch())
    with pytest.raises(ValueError, match="name at least one parameter"):
        fit(model, punch_record, [])
    with pytest.raises(ValueError, match="geometry.mesh_size_mm shape the mesh"):
        fit(model, punch_record, ["geometry.mesh_size_mm"])
    with pytest.raises(KeyError, match="'C10' is not a parameter of this model"):
        fit(model, punch_record, ["C10"])
    late = Record("late.csv", np.array([10.0, 11.0, 12.0]), np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match="fewer than two of the model's output steps"):
        fit(model, late, ["C10_Pa"])


def test_starts_shared_over_ranks_give_the_single_rank_answer(punch_record):
    """Three starts, each rank with a COMM_SELF model: run over COMM_WORLD (on 2 ranks: starts 0 and 2 on rank 0,
    1 on rank 1) and all on this rank alone, the same best fit."""
    from mpi4py import MPI

    def fitted(starts_comm):
        model = liverfx.prepare(punch(), comm=MPI.COMM_SELF)
        model.set_parameters({"C10_Pa": 600.0})
        return fit(model, punch_record, ["C10_Pa"], tare=0.01, starts=3, seed=4, tasks_comm=starts_comm)

    from liverfx.analysis.identify import _Problem, _starts

    # the drawn starts are numbers (a log(0) bound is -inf, and inf - inf made them NaN, so they failed unseen)
    model = liverfx.prepare(punch(), comm=MPI.COMM_SELF)
    drawn = _starts(_Problem([(model, punch_record)], ["material.C10_Pa"], [None], [()]), 3, 4)
    assert len(drawn) == 3 and all(np.all(np.isfinite(x)) for x in drawn)
    shared, alone = fitted(MPI.COMM_WORLD), fitted(None)
    assert shared.value("material.C10_Pa") == alone.value("material.C10_Pa")
    assert shared.estimates["material.C10_Pa"].stderr == alone.estimates["material.C10_Pa"].stderr
    assert shared.starts == alone.starts == 3


def test_difference_runs_shared_over_ranks_give_the_single_rank_answer():
    """One start of a Prony fit (finite-difference sensitivities), each rank with a COMM_SELF model: the
    Jacobians' perturbed runs shared over COMM_WORLD and all on this rank alone, the same fit to the bit."""
    from mpi4py import MPI

    scenario = punch(**{"material.viscous": True, "loading.time_s": [0.0, 1.0, 6.0],
                        "loading.value": [0.0, 4.0, 4.0], "loading.steps": 12})
    record = synthetic(scenario, noise_N=5e-4, tare_N=0.0, seed=5)
    model = liverfx.prepare(scenario, comm=MPI.COMM_SELF)
    start = {"alpha[0]": 0.8 * model.values["material.prony.alpha[0]"],
             "tau_s[0]": 1.6 * model.values["material.prony.tau_s[0]"]}

    def fitted(tasks_comm):
        model.set_parameters(start)
        return fit(model, record, ["alpha[0]", "tau_s[0]"], tare=0.0, tasks_comm=tasks_comm)

    shared, alone = fitted(MPI.COMM_WORLD), fitted(None)
    for name in ("material.prony.alpha[0]", "material.prony.tau_s[0]"):
        assert shared.estimates[name].value == alone.estimates[name].value
        assert shared.estimates[name].stderr == alone.estimates[name].stderr
    # every rank runs the unperturbed evaluations, and the perturbed ones are shared
    assert shared.forward_runs > alone.forward_runs or MPI.COMM_WORLD.size == 1
    assert MPI.COMM_WORLD.allgather(shared.forward_runs) == [shared.forward_runs] * MPI.COMM_WORLD.size

    # two starts shared over the ranks with this model: each rank summarises the best start alone (a shared
    # evaluation there waited forever when only one rank's cache held the point)
    def two_starts(tasks_comm):
        model.set_parameters(start)
        return fit(model, record, ["alpha[0]", "tau_s[0]"], tare=0.0, starts=2, seed=1, max_evaluations=6,
                   tasks_comm=tasks_comm)

    shared, alone = two_starts(MPI.COMM_WORLD), two_starts(None)
    assert shared.estimates["material.prony.alpha[0]"].value == alone.estimates["material.prony.alpha[0]"].value


def test_starts_shared_over_ranks_refuse_a_model_spread_over_them(punch_record):
    from mpi4py import MPI

    if MPI.COMM_WORLD.size == 1:
        pytest.skip("one rank shares no starts: run under mpirun -n 2")
    with pytest.raises(ValueError, match="prepare them with comm=MPI.COMM_SELF"):
        fit(liverfx.prepare(punch()), punch_record, ["C10_Pa"], starts=2, tasks_comm=MPI.COMM_WORLD)


class JumpyModel:
    """A stand-in model with the response p t^2 whose sensitivity is undefined (NaN) from t = 0.5 s on, as an
    insertion's is after a release decision changed: the fit must take the secant there."""

    def __init__(self):
        from types import SimpleNamespace

        from liverfx.model import ModelParameter

        self.p = 2.0
        self.comm = SimpleNamespace(size=1)
        self.forward_runs = 0
        self.response = "force_N"
        #: as a Model with a derived channel radius holds it (Model.held)
        self.held = {"geometry.channel_radius_mm": "0.286 mm, derived once and held"}
        self._parameters = {"tool.p": ModelParameter("tool.p", self.p, "a number", 0.0, 10.0)}
        times = np.linspace(0.1, 1.0, 10)
        self.scenario = SimpleNamespace(source="jumpy.toml", loading=SimpleNamespace(step_times_s=lambda: times))

    @property
    def values(self):
        return {"tool.p": self.p}

    def resolve(self, name):
        return "tool.p"

    def set_parameters(self, values):
        self.p = float(values["tool.p"])

    def direct_sensitivities(self, names):
        return False

    def evaluate(self, values=None, sensitivities=(), differences="central", tasks_comm=None, base=None):
        from liverfx.model import History

        if values:
            self.set_parameters(values)
        self.forward_runs += 1
        t = self.scenario.loading.step_times_s()
        rows = [{"time_s": ti, "force_N": self.p * ti ** 2} for ti in t]
        slopes = {"tool.p": np.where(t < 0.5, t ** 2, np.nan)} if sensitivities else {}
        return History(["time_s", "force_N"], rows, self.values, "force_N", slopes)


def test_an_undefined_sensitivity_is_replaced_by_a_secant_and_reported():
    model = JumpyModel()
    t = np.linspace(0.0, 1.0, 101)
    record = Record("jumpy.csv", t, t, 3.0 * t ** 2 + np.random.default_rng(0).normal(0.0, 1e-3, t.size))
    result = fit(model, record, ["tool.p"], tare=0.0)
    assert result.value("tool.p") == pytest.approx(3.0, abs=3 * result.estimates["tool.p"].stderr)
    assert any("tool.p: from 0.5 s a release decision changed" in w for w in result.warnings), result.warnings
    # what the model held while p moved is in the report and the numbers
    assert result.held == ["geometry.channel_radius_mm = 0.286 mm, derived once and held"]
    assert "held: geometry.channel_radius_mm = 0.286 mm" in result.report()
    assert result.as_dict()["held"] == result.held
    assert not result.stuck


class KinkedModel(JumpyModel):
    """The response p t^2, falling by 1 for p above 2 (a release that comes earlier with a stiffer tissue), its
    sensitivity the smooth part's: from p = 2 a record of p = 3 asks for a step up, and every step up is worse."""

    def evaluate(self, values=None, sensitivities=(), differences="central", tasks_comm=None, base=None):
        from liverfx.model import History

        if values:
            self.set_parameters(values)
        self.forward_runs += 1
        t = self.scenario.loading.step_times_s()
        force = self.p * t ** 2 - (1.0 if self.p > 2.0 else 0.0)
        rows = [{"time_s": ti, "force_N": fi} for ti, fi in zip(t, force)]
        return History(["time_s", "force_N"], rows, self.values, "force_N",
                       {"tool.p": t ** 2} if sensitivities else {})


def test_a_fit_that_takes_no_step_from_its_start_says_so():
    t = np.linspace(0.0, 1.0, 101)
    noise = np.random.default_rng(1).normal(0.0, 1e-3, t.size)
    stuck = fit(KinkedModel(), Record("kinked.csv", t, t, 3.0 * t ** 2 + noise), ["tool.p"], tare=0.0)
    assert stuck.stuck and stuck.value("tool.p") == 2.0
    assert any("no step from the start was accepted" in w for w in stuck.warnings), stuck.warnings
    # it stops after STUCK_TRIALS worse trials, not at the step tolerance (about 15 more runs of an insertion)
    from liverfx.analysis.identify import STUCK_TRIALS

    assert stuck.message == f"{STUCK_TRIALS} trial steps from the start were all worse than it"
    assert stuck.forward_runs <= STUCK_TRIALS + 3
    # below the kink the fit moves, and is not stuck
    moved = fit(KinkedModel(), Record("kinked.csv", t, t, 1.5 * t ** 2 + noise), ["tool.p"], tare=0.0)
    assert not moved.stuck and moved.value("tool.p") == pytest.approx(1.5, abs=0.01)


class SmoothModel(JumpyModel):
    """p t^2 with its sensitivity everywhere."""

    def evaluate(self, values=None, sensitivities=(), differences="central", tasks_comm=None, base=None):
        history = super().evaluate(values, sensitivities, differences, tasks_comm, base)
        if sensitivities:
            history.sensitivities["tool.p"] = self.scenario.loading.step_times_s() ** 2
        return history


def test_a_joint_fit_leaves_out_each_records_own_windows():
    """exclude_s_by_record: one list of windows per record, each applied to its record only (the discrepancy
    workflow's held-out data of several records); given with exclude_s, or one list short, it is refused."""
    t = np.linspace(0.0, 1.0, 101)
    rng = np.random.default_rng(3)
    pairs = [(SmoothModel(), Record(f"r{i}.csv", t, t, 3.0 * t ** 2 + rng.normal(0.0, 1e-3, t.size)))
             for i in range(2)]
    result = fit(pairs, parameters=["tool.p"], tare=0.0, exclude_s_by_record=[[(0.25, 0.55)], []])
    first, second = result.records
    assert not np.any((first.time_s >= 0.25) & (first.time_s <= 0.55)) and first.time_s.size == 7
    assert second.time_s.size == 10
    assert result.value("tool.p") == pytest.approx(3.0, abs=3 * result.estimates["tool.p"].stderr)
    with pytest.raises(ValueError, match="not both"):
        fit(pairs, parameters=["tool.p"], tare=0.0, exclude_s=[(0.1, 0.2)], exclude_s_by_record=[[], []])
    with pytest.raises(ValueError, match="1 lists of excluded windows for 2 records"):
        fit(pairs, parameters=["tool.p"], tare=0.0, exclude_s_by_record=[[]])


def test_a_fit_with_no_more_steps_than_unknowns_is_refused_naming_the_counts():
    """A validation that holds out most steps (every second one, say) can leave fewer steps than a fit has
    unknowns; least squares would return an arbitrary point without a word."""
    t = np.linspace(0.0, 1.0, 101)
    record = Record("few.csv", t, t, 3.0 * t ** 2 + np.random.default_rng(4).normal(0.0, 1e-3, t.size))
    # the stand-in's steps are 0.1, 0.2, ..., 1.0: leave 0.1 and 0.2 for the parameter and the tare
    every_step = [(s - 0.01, s + 0.01) for s in np.linspace(0.3, 1.0, 8)]
    with pytest.raises(DataError, match=r"few.csv: 2 output steps left to fit 2 unknowns \(1 parameters and 1 tares\)"):
        fit([(SmoothModel(), record)], parameters=["tool.p"], exclude_s=every_step)
    result = fit([(SmoothModel(), record)], parameters=["tool.p"], tare=0.0, exclude_s=every_step)
    assert result.records[0].time_s.size == 2
    with pytest.raises(DataError, match=r"\(9 windows from 0.09 to 1.01 s\)"):
        fit([(SmoothModel(), record)], parameters=["tool.p"], exclude_s=[(0.09, 0.11)] + every_step)


class RefusingModel(JumpyModel):
    """The response p^3 t^2 of a model that cannot run p above 2.5: its scenario refuses the value (as
    mooney_rivlin_5 refuses C10 + C01 <= 0) or, with ``fails``, a step of the load history fails there. From p = 2
    the first Gauss-Newton step towards a record of p = 2.48 goes past 2.5."""

    fails = False

    def evaluate(self, values=None, sensitivities=(), differences="central", tasks_comm=None, base=None):
        from liverfx.model import History
        from liverfx.scenario import ScenarioError
        from liverfx.solve.stepper import StepFailedError

        if values:
            if float(values["tool.p"]) > 2.5:
                if self.fails:
                    raise StepFailedError(3, 0.3, 0.1, "the nonlinear solve diverged")
                raise ScenarioError(f"refusing.toml: [tool] p must be <= 2.5, got {float(values['tool.p']):g}")
            self.set_parameters(values)
        self.forward_runs += 1
        t = self.scenario.loading.step_times_s()
        rows = [{"time_s": ti, "force_N": self.p ** 3 * ti ** 2} for ti in t]
        return History(["time_s", "force_N"], rows, self.values, "force_N",
                       {"tool.p": 3.0 * self.p ** 2 * t ** 2} if sensitivities else {})


@pytest.mark.parametrize("fails, reason", [(False, r"\[tool\] p must be <= 2.5, got "),
                                           (True, r"step 3 from t = 0.3 s failed .*: the nonlinear solve diverged")])
def test_a_trial_step_the_model_cannot_run_is_shortened_and_reported(fails, reason):
    import re

    t = np.linspace(0.0, 1.0, 101)
    noise = np.random.default_rng(2).normal(0.0, 1e-3, t.size)
    record = Record("refusing.csv", t, t, 2.48 ** 3 * t ** 2 + noise)
    model = RefusingModel()
    model.fails = fails
    result = fit(model, record, ["tool.p"], tare=0.0)
    assert result.value("tool.p") == pytest.approx(2.48, abs=1e-3)
    assert not result.stuck
    refused = [w for w in result.warnings if "went where the model refuses its values" in w]
    assert len(refused) == 1 and re.search(reason, refused[0]), result.warnings
    # a start the model cannot run is no trial: the fit ends with the model's reason
    from liverfx.scenario import ScenarioError
    from liverfx.solve.stepper import StepFailedError

    refused_start = RefusingModel()
    refused_start.p, refused_start.fails = 3.0, fails
    with pytest.raises(StepFailedError if fails else ScenarioError, match=reason + ("" if fails else "3$")):
        fit(refused_start, record, ["tool.p"], tare=0.0)
