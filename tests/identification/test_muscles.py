"""The muscles and the FES delay from the stimulation and fatigue blocks."""

from __future__ import annotations

import pytest

from hneuro.io.names import FES_MUSCLES


def test_peak_torques_and_activation(full_identification, truth):
    for g in FES_MUSCLES:
        tm = full_identification.estimate(f"muscles.{g}.tau_max_Nm")
        assert tm.identifiable
        assert tm.estimate == pytest.approx(truth.muscles[g].tau_max_Nm, rel=0.10)
        ta = full_identification.estimate(f"muscles.{g}.T_act_s")
        assert ta.estimate == pytest.approx(truth.muscles[g].T_act_s, rel=0.25)
        assert full_identification.subject.muscles[g].tau_max_Nm == tm.estimate


def test_peak_torque_standard_errors_cover_truth(full_identification, truth):
    # kf, ke: the knee's Γ is precise; the ankle's peak torques carry the foot's and the
    # passive scale's small errors, which their statistical SE does not (see the report)
    for g in ("kf", "ke"):
        e = full_identification.estimate(f"muscles.{g}.tau_max_Nm")
        assert abs(e.estimate - truth.muscles[g].tau_max_Nm) <= 3 * e.std_error


def test_fatigue_of_the_fatigued_muscle(full_identification, truth):
    e = full_identification.estimate("muscles.ke.T_f_s")
    assert e.identifiable
    assert e.estimate == pytest.approx(truth.muscles["ke"].T_f_s, rel=0.25)
    assert abs(e.estimate - truth.muscles["ke"].T_f_s) <= 2 * e.std_error
    kf = full_identification.estimate("muscles.kf.T_f_s")  # never fatigued: the prior
    assert not kf.identifiable and kf.estimate == kf.prior and "prior" in kf.note


def test_delay(full_identification):
    assert full_identification.fes_delay_s == pytest.approx(0.03, abs=0.01)
