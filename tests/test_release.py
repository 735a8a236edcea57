"""The crack loop's release controller: its settings, the prescreen and its calibration, the ratio trend."""

import pytest

from liverfx.release import (CALIBRATED_PRESCREEN, CALIBRATION_SPREAD_FACTOR, CALIBRATION_TRIALS,
                             COARSE_RELEASE_SUBSTEPS, NO_TRIAL, RELEASE_PATH_TOLERANCE, ReleaseController,
                             ReleaseSettings)


@pytest.mark.parametrize("field, value", [("release_fraction", 0.0), ("release_substeps", 0),
                                          ("release_substeps", 2.5), ("release_prescreen", -0.1),
                                          ("max_releases_per_step", 0), ("ratio_step", float("nan")),
                                          ("max_ratio_substeps", True)])
def test_settings_name_the_field_and_the_value(field, value):
    with pytest.raises(ValueError, match=rf"ReleaseSettings: {field} must be .*, got {value!r}"):
        ReleaseSettings(**{field: value})


def test_the_estimate_is_calibrated_by_the_trials_solved_both_ways():
    control = ReleaseController(ReleaseSettings(release_prescreen=0.5))
    assert control.estimate_may_pay(0.0, estimate_Nmm=0.5, surplus_Nmm=0.0, cost_Nmm=1.0)
    assert control.last_trial.ratio == 0.5
    for freed in (0.8, 0.8, 0.76):  # the paths free 2, 2 and 1.9 times their estimates
        control.estimate_may_pay(0.0, estimate_Nmm=0.4, surplus_Nmm=0.0, cost_Nmm=1.0)
        control.record_path(0.0, freed, substeps=16, estimated=True, one_trapezoid_Nmm=0.4, cost_Nmm=1.0)
    assert CALIBRATION_TRIALS == 3
    # calibrated by the largest ratio, 2 x 0.46 reaches 0.9 x cost (the spread, 0.05, asks for no more than
    # 1 - 5 x 0.05); the uncalibrated 0.46 would not reach 0.5 x cost
    assert CALIBRATED_PRESCREEN == 0.9 and CALIBRATION_SPREAD_FACTOR == 5.0
    assert control.estimate_may_pay(0.0, estimate_Nmm=0.46, surplus_Nmm=0.0, cost_Nmm=1.0)
    assert control.last_trial.available_Nmm == pytest.approx(0.92)
    control.reset()
    assert control.trial_log == [] and control.last_trial is NO_TRIAL


def test_a_calibration_that_scatters_little_solves_paths_only_close_to_the_cost():
    control = ReleaseController(ReleaseSettings(release_prescreen=0.5))
    for freed in (0.8, 0.801, 0.8):  # ratios 2, 2.0025, 2: spread 1.25e-3, so paths from 1 - 5 x 1.25e-3
        control.estimate_may_pay(0.0, estimate_Nmm=0.4, surplus_Nmm=0.0, cost_Nmm=1.0)
        control.record_path(0.0, freed, substeps=16, estimated=True, one_trapezoid_Nmm=0.4, cost_Nmm=1.0)
    assert not control.estimate_may_pay(0.0, estimate_Nmm=0.46, surplus_Nmm=0.0, cost_Nmm=1.0)  # 0.921
    assert not control.estimate_may_pay(0.0, estimate_Nmm=0.49, surplus_Nmm=0.0, cost_Nmm=1.0)  # 0.981 < 0.99375
    assert control.estimate_may_pay(0.0, estimate_Nmm=0.4965, surplus_Nmm=0.0, cost_Nmm=1.0)  # 0.9942


def test_a_coarser_path_is_kept_only_when_richardson_puts_its_error_within_the_tolerance():
    control = ReleaseController()
    assert COARSE_RELEASE_SUBSTEPS == 4 and RELEASE_PATH_TOLERANCE == 2e-3
    assert control.path_substeps() == (4, 8, 16)
    assert ReleaseController(ReleaseSettings(release_substeps=8)).path_substeps() == (4, 8)
    assert ReleaseController(ReleaseSettings(release_prescreen=0.0)).path_substeps() == (16,)
    # 4 substeps against one trapezoid over the same path: (4^2 - 1) x 2e-3 = 0.03 of the cost
    assert control.keeps_path(4, freed_Nmm=1.0, reference_Nmm=1.029, reference_substeps=1, cost_Nmm=1.0)
    assert not control.keeps_path(4, freed_Nmm=1.0, reference_Nmm=1.031, reference_substeps=1, cost_Nmm=1.0)
    # 8 against 4: (2^2 - 1) x 2e-3 = 0.006 of the cost
    assert control.keeps_path(8, freed_Nmm=1.0, reference_Nmm=1.0059, reference_substeps=4, cost_Nmm=1.0)
    assert not control.keeps_path(8, freed_Nmm=1.0, reference_Nmm=1.0061, reference_substeps=4, cost_Nmm=1.0)
    assert control.keeps_path(16, freed_Nmm=1.0, reference_Nmm=2.0, reference_substeps=8, cost_Nmm=1.0)


def test_the_ratio_trend_splits_the_steps_before_rupture_and_skips_hopeless_trials():
    control = ReleaseController(ReleaseSettings(ratio_step=0.1, max_ratio_substeps=4))
    for t, ratio in ((1.0, 0.1), (2.0, 0.2)):
        control.record_decision(ratio, ratio, 1.0)
        control.close_step(t)
    control.close_step(2.5)  # no new trial: the trend stays
    assert control.interval_substeps(3.0, released_nodes=0) == 1  # predicted 0.3: far from rupture
    assert control.interval_substeps(10.0, released_nodes=0) == 4  # predicted 1.0, capped at 4
    assert control.interval_substeps(10.0, released_nodes=1) == 1  # after rupture no splitting
    # predicted 0.22 < 0.5 x prescreen: skipped, except every fourth step
    assert [control.skip_trial(2.2, released_nodes=0) for _ in range(4)] == [True, True, True, False]


def test_far_from_the_paths_share_trials_are_sparse_and_near_it_every_step_is_tried():
    control = ReleaseController(ReleaseSettings(release_prescreen=0.5))
    for t, ratio in ((1.0, 0.3), (2.0, 0.35)):
        control.record_decision(ratio, ratio, 1.0)
        control.close_step(t)
    # predicted 0.375 at 2.5: the gap to 0.5 is not yet halved (0.425), so the trial waits
    assert control.skip_trial(2.5, released_nodes=0)
    assert not control.skip_trial(3.6, released_nodes=0)  # predicted 0.43: tried
    assert not control.skip_trial(2.5, released_nodes=1)  # after rupture every step


def test_the_estimate_is_left_out_only_where_it_would_pass_the_prescreen():
    control = ReleaseController(ReleaseSettings(release_prescreen=0.5))
    assert control.estimate_needed(0.0, surplus_Nmm=0.0, cost_Nmm=1.0)  # no trend, nothing accepted
    for t, ratio in ((1.0, 0.3), (2.0, 0.4)):
        control.record_decision(ratio, ratio, 1.0)
        control.close_step(t)
    assert control.estimate_needed(2.5, surplus_Nmm=0.0, cost_Nmm=1.0)  # the trend predicts 0.45 < 0.5
    assert not control.estimate_needed(3.5, surplus_Nmm=0.0, cost_Nmm=1.0)  # 0.55
    # releases accepted in this step: their freed energies, extrapolated, decide (the trend does not)
    control.record_release(0.7)
    assert not control.estimate_needed(2.5, surplus_Nmm=0.0, cost_Nmm=1.0)  # 0.7
    control.record_release(0.4)
    assert control.estimate_needed(3.5, surplus_Nmm=0.0, cost_Nmm=1.0)  # 0.1
    assert not control.estimate_needed(3.5, surplus_Nmm=0.45, cost_Nmm=1.0)  # 0.1 + the surplus 0.45
    control.close_step(3.5)  # a new step starts with the trend again
    assert control.estimate_needed(2.5, surplus_Nmm=0.0, cost_Nmm=1.0)


def test_a_path_solved_without_an_estimate_is_logged_with_its_one_trapezoid():
    control = ReleaseController(ReleaseSettings(release_prescreen=0.5))
    control.record_path(1.0, 0.8, substeps=4, estimated=False, one_trapezoid_Nmm=0.79, cost_Nmm=1.0)
    (trial,) = control.trial_log
    assert (trial.time_s, trial.estimate_Nmm, trial.cost_Nmm, trial.freed_Nmm, trial.substeps, trial.estimated,
            trial.one_trapezoid_Nmm) == (1.0, 0.79, 1.0, 0.8, 4, False, 0.79)
    restored = ReleaseController(control.settings)
    restored.restore_checkpoint_state(control.checkpoint_state())
    assert restored.trial_log == control.trial_log
