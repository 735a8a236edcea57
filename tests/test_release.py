"""The crack loop's release controller: its settings, the prescreen and its calibration, the ratio trend."""

import pytest

from liverfx.release import (CALIBRATED_PRESCREEN, CALIBRATION_TRIALS, COARSE_RELEASE_SUBSTEPS, NO_TRIAL,
                             ReleaseController, ReleaseSettings)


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
    for _ in range(CALIBRATION_TRIALS):  # each path frees twice its estimate
        control.estimate_may_pay(0.0, estimate_Nmm=0.4, surplus_Nmm=0.0, cost_Nmm=1.0)
        control.record_path(0.8, substeps=16)
    # calibrated, 2 x 0.46 reaches 0.9 x cost; the uncalibrated 0.46 would not reach 0.5 x cost
    assert CALIBRATED_PRESCREEN == 0.9
    assert control.estimate_may_pay(0.0, estimate_Nmm=0.46, surplus_Nmm=0.0, cost_Nmm=1.0)
    assert control.last_trial.available_Nmm == pytest.approx(0.92)
    control.reset()
    assert control.trial_log == [] and control.last_trial is NO_TRIAL


def test_a_coarse_path_is_kept_only_when_it_agrees_with_the_estimate():
    control = ReleaseController()
    assert control.path_substeps(estimated=True) == (COARSE_RELEASE_SUBSTEPS, 16)
    assert control.path_substeps(estimated=False) == (16,)
    assert control.keeps_path(COARSE_RELEASE_SUBSTEPS, freed_Nmm=1.0, estimate_Nmm=1.01, cost_Nmm=1.0)
    assert not control.keeps_path(COARSE_RELEASE_SUBSTEPS, freed_Nmm=1.0, estimate_Nmm=1.1, cost_Nmm=1.0)
    assert control.keeps_path(16, freed_Nmm=1.0, estimate_Nmm=2.0, cost_Nmm=1.0)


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
