"""``identify``: a subject's numbers from a calibration recording, starting from a prior subject.

Two stages (see :mod:`hneuro.identification.rigid`, :mod:`hneuro.identification.muscles`): the
rigid body and passive torque from the motors blocks (linear least squares, seconds), then the
muscles from the stimulation and fatigue blocks (Ipopt), both equation error on the same
filtered signals.
Every estimate carries its prior, standard error (Fisher information, Newey–West for the
correlated residuals; the rigid body's also its sensitivity to the differentiating filter) and
whether the recording identified it; what it does not keeps the prior, with the reason.
"""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hneuro.identification import muscles as mus
from hneuro.identification import rigid
from hneuro.identification import signals as sig
from hneuro.io.atomic import write_text_atomic
from hneuro.io.errors import ConfigError
from hneuro.io.names import FES_MUSCLES, JOINTS, SEGMENTS
from hneuro.io.recording import DELAY_KEY, JSON_FILE, Recording
from hneuro.io.settings import SUBJECT
from hneuro.io.subject import Subject
from hneuro.io.subjectwriter import subject_toml
from hneuro.model.layout import FES_INDEX
from hneuro.model.leg import Leg

REL_SE_RIGID = 0.1  # identifiable: relative standard error below this
REL_SE_MUSCLE = 0.25
# A motors block that claims the rigid body must move the hip and the knee this much [rad]
# (peak to peak of the measured angle): else it carries no information on it.
MIN_MOTION_RAD = 0.035
FILTER_CHECK = 0.7  # the rigid fit again with the filter window × this (systematic-error term)
# Every torque the fit sees is the motors' κ·a (or a torque measured through the motor current):
# κ is the device's, known to about ±10 % (estimate, docs/parameters.md: "motor torque from motor
# current through the torque constant, to about ±5-10 %"). The recording cannot tell a 10 %
# weaker motor from a 10 % lighter leg with 10 % weaker muscles, so every torque-scaled estimate
# carries that common factor: its SD (uniform in ±10 %: 0.1/√3) is added to their standard errors.
MOTOR_TORQUE_ERROR = 0.10
TORQUE_SCALED = ("mass_kg", "inertia_kgm2", "passive.scale", "tau_max_Nm")
UNITS = {"mass_kg": "kg", "inertia_kgm2": "kg·m²", "scale": "1", "tau_max_Nm": "N·m",
         "T_act_s": "s", "T_f_s": "s", "T_r_s": "s"}


@dataclass(frozen=True)
class Estimate:
    """One identified number: its dotted key, unit, prior, estimate, standard error,
    whether the recording identified it (else the estimate is the prior) and a note."""

    key: str
    unit: str
    prior: float | None
    estimate: float
    std_error: float | None
    identifiable: bool
    note: str = ""


@dataclass(frozen=True)
class Identification:
    """What :func:`identify` found: the identified ``subject``, per-parameter ``estimates``,
    ``residual_rms`` per signal [N·m], the FES delay [s], seconds per stage and notes."""

    subject: Subject
    estimates: tuple[Estimate, ...]
    residual_rms: dict[str, float]
    fes_delay_s: float
    timings: dict[str, float]
    notes: tuple[str, ...] = ()
    recording: str | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    def estimate(self, key: str) -> Estimate:
        return next(e for e in self.estimates if e.key == key)

    def to_json(self) -> str:
        def num(x: float | None) -> float | None:
            return None if x is None or not np.isfinite(x) else float(x)

        data = {
            "format": 1,
            "subject": self.subject.name,
            "recording": self.recording,
            "fes_delay_s": self.fes_delay_s,
            "estimates": [{**dataclasses.asdict(e), "prior": num(e.prior),
                           "estimate": num(e.estimate), "std_error": num(e.std_error)}
                          for e in self.estimates],
            "residual_rms": self.residual_rms,
            "timings_s": self.timings,
            "notes": list(self.notes),
        }
        return json.dumps(data, indent=1, ensure_ascii=False) + "\n"


def identification_text(ident: Identification) -> str:
    """The one-screen summary ``hneuro identify`` prints: per parameter its prior, estimate ±
    standard error and whether the recording identified it; the fit's residuals; the time."""
    from hneuro.io.names import clinical_label

    rows = [("parameter", "prior", "estimate", "± SE", "")]
    for e in ident.estimates:
        if e.key.endswith("inertia_kgm2"):
            continue  # reported in identification.json, not a subject-file key
        prior = "—" if e.prior is None else f"{e.prior:.4g}"
        est = "—" if not np.isfinite(e.estimate) else (
            f"{1e3 * e.estimate:.1f} ms" if e.key == "fes_delay_s" else f"{e.estimate:.4g}")
        se = "—" if e.std_error is None else (
            f"{1e3 * e.std_error:.1f} ms" if e.key == "fes_delay_s" else f"{e.std_error:.2g}")
        unit = "" if e.key == "fes_delay_s" or e.unit in ("1", "-") else f" {e.unit}"
        parts = e.key.split(".")
        name = (f"{clinical_label(parts[1])}: {parts[2]}" if parts[0] == "muscles" else e.key)
        rows.append((name, prior, est + unit, se, "identified" if e.identifiable else
                     "prior kept"))
    widths = [max(len(r[i]) for r in rows) for i in range(5)]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip()
             for r in rows]
    rms = ", ".join(f"{k.removesuffix('_Nm')} {v:.2f} N·m" for k, v in ident.residual_rms.items())
    lines += [f"residual RMS: {rms}",
              f"identified in {ident.timings.get('total_s', float('nan')):.1f} s"]
    return "\n".join(lines)


def write_identification(folder: str | Path, ident: Identification) -> Path:
    """``subject.toml`` (the identified subject; the FES delay as a comment) and
    ``identification.json`` into ``folder`` (created), atomically; returns the folder."""
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    header = (f"Identified by hneuro identify from {ident.recording or 'a recording'}.\n"
              f"FES delay (no subject-file key; the plant's is plant.fes_delay_s): "
              f"fes_delay_s = {ident.fes_delay_s:.4f}\n"
              f"Per-parameter estimates and standard errors: identification.json")
    write_text_atomic(out / "subject.toml", subject_toml(ident.subject, header,
                                                         path=out / "subject.toml"))
    write_text_atomic(out / "identification.json", ident.to_json())
    return out


def identify(subject: Subject, recording: Recording, *, progress: bool | None = None,
             filter_check: bool = True) -> Identification:
    """The subject's numbers from ``recording``, ``subject`` being the prior (nothing else is
    read). ``filter_check``: the muscles' standard errors include the fit's sensitivity to the
    differentiating filter (a second fit, about 2.5 × the time); without it the estimates are
    the same and their muscle standard errors smaller than they should be (a campaign's
    identified model, which uses the estimates only). :class:`ConfigError` naming the
    recording and the block or key if it cannot: no motors block, a key a block claims to
    excite that it cannot have excited.
    """
    say = (lambda msg: print(msg, flush=True)) if progress else (lambda msg: None)
    rec = recording
    where = (rec.source / JSON_FILE) if rec.source is not None else "recording"
    _check_claims(rec, where)
    if not rec.blocks_of("motors"):
        raise ConfigError(where, "blocks", "no motors block: the rigid body and passive torque "
                          "need one (stimulation off, the motors moving the leg)")
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    rate, dt = rec.rate_hz, 1.0 / rec.rate_hz
    leg = Leg.from_subject(subject)
    quiet = rigid.muscles_quiet(subject, rec)
    motor_rows = np.zeros(len(rec.t), bool)
    for b in rec.blocks_of("motors"):
        motor_rows |= b.mask(rec.t)
    rows = motor_rows & quiet
    if rows.sum() < 10 * sig.window(rate):
        raise ConfigError(where, "blocks", f"the motors blocks leave {int(rows.sum())} samples "
                          "with the muscles at rest; too few for the rigid body")
    tau_raw = rigid.motor_torque(subject, rec)
    samples = {}
    for factor in (1.0, FILTER_CHECK):
        win = sig.WINDOW_S * factor
        samples[factor] = _samples(subject, leg, rec, tau_raw, rate, win)
    say("identify: rigid body and passive torque (motors blocks)")
    rb = rigid.fit_rigid(subject, leg, samples[1.0], rows, rel_se_max=REL_SE_RIGID)
    rb_check = rigid.fit_rigid(subject, leg, samples[FILTER_CHECK], rows,
                               rel_se_max=REL_SE_RIGID)
    # the estimate's sensitivity to the filter (its noise against its smoothing): systematic
    systematic = np.where(rb.fit.free & rb_check.fit.free,
                          rb.fit.estimate - rb_check.fit.estimate, 0.0)
    se_rigid = np.hypot(rb.fit.std_error, systematic)
    rigid_cov = rb.cov + np.diag(systematic**2)
    timings["rigid_s"] = time.perf_counter() - t0
    _refuse_uninformed(rec, where, rb.fit.names, motors=True)

    # ---------------------------------------------------------------- muscles
    t1 = time.perf_counter()
    s = samples[1.0]
    stim_rows = np.zeros(len(rec.t), bool)
    fat_rows = np.zeros(len(rec.t), bool)
    pulse_rows = np.zeros(len(rec.t), bool)
    for b in rec.blocks:
        if b.kind in ("stimulation", "fatigue"):
            stim_rows |= b.mask(rec.t)
        if b.kind == "fatigue":
            fat_rows |= b.mask(rec.t)
        if b.kind == "stimulation":
            pulse_rows |= b.mask(rec.t)
    u = rec.u[:, FES_INDEX]
    free = np.zeros((4, len(mus.FIELDS)), bool)
    for i in range(4):
        if np.any(u[stim_rows, i] > 0):
            free[i, :2] = True
        if np.any(u[fat_rows, i] > 0):
            free[i, 2:] = True
    _refuse_uninformed(rec, where, MUSCLE_KEYS, motors=False)
    mr = None
    if free.any():
        say("identify: muscles (stimulation and fatigue blocks)")

        def muscle_data(s: rigid.Samples, rb: rigid.RigidResult) -> mus.MuscleData:
            return mus.MuscleData(mus.shapes(subject, s.q, s.v), u,
                                  (rb.torque(s) - s.tau_motor)[:, 1:], stim_rows,
                                  np.maximum(rb.sigma[1:], 1e-3), dt, sig.window(rate),
                                  rb.torque_jacobian(s)[:, 1:], rigid_cov)

        mr = mus.fit_muscles(subject, muscle_data(s, rb), free, rel_se_max=REL_SE_MUSCLE,
                             pulses=pulse_rows)
    if mr is not None and filter_check:
        # as for the rigid body: the fit again on the narrower filter's signals, at the same
        # delay; how far it moves is the filter's share of the error (its smoothing against
        # its noise), which the residuals cannot show
        check = mus.fit_muscles(subject, muscle_data(samples[FILTER_CHECK], rb_check),
                                mr.fit.free.reshape(free.shape), rel_se_max=np.inf,
                                delay_s=mr.delay_s)
        both = mr.fit.free & check.fit.free
        systematic_mus = np.where(both, mr.fit.estimate - check.fit.estimate, 0.0)
        mr = dataclasses.replace(mr, fit=dataclasses.replace(
            mr.fit, std_error=np.hypot(mr.fit.std_error, systematic_mus)))
    timings["muscles_s"] = time.perf_counter() - t1

    # ---------------------------------------------------------------- the result
    estimates = _rigid_estimates(subject, rb, se_rigid)
    estimates += _muscle_estimates(subject, mr, free)
    estimates = [_with_motor_error(e) for e in estimates]
    delay = float(mr.delay_s) if mr is not None else float("nan")
    estimates.append(Estimate(
        DELAY_KEY, "s", None, delay, float(mr.delay_se_s) if mr is not None else None,
        mr is not None, "grid over whole samples, refined by a parabola; no subject-file key"
        if mr is not None else "no stimulation in the recording"))
    ident_subject = rb.subject
    if mr is not None:
        ident_subject = dataclasses.replace(ident_subject, muscles=mr.subject.muscles)
    ident_subject = dataclasses.replace(ident_subject, file=None)
    rms = {f"torque.{j}_Nm": float(r) for j, r in zip(JOINTS, rb.residual_rms, strict=True)}
    if mr is not None:
        rms |= {f"muscle_torque.{j}_Nm": float(r)
                for j, r in zip(JOINTS[1:], mr.residual_rms, strict=True)}
    timings["total_s"] = time.perf_counter() - t0
    return Identification(ident_subject, tuple(estimates), rms, delay, timings, rb.notes,
                          str(rec.source) if rec.source is not None else None)


def _with_motor_error(e: Estimate) -> Estimate:
    """``e`` with the motors' torque-constant uncertainty in its standard error, if it scales
    with the torques (:data:`MOTOR_TORQUE_ERROR`)."""
    if not e.identifiable or e.std_error is None or not e.key.endswith(TORQUE_SCALED):
        return e
    common = MOTOR_TORQUE_ERROR / np.sqrt(3.0) * abs(e.estimate)
    return dataclasses.replace(e, std_error=float(np.hypot(e.std_error, common)))


MUSCLE_KEYS = tuple(f"muscles.{g}.{f}" for g in FES_MUSCLES for f in mus.FIELDS)


def _samples(subject: Subject, leg: Leg, rec: Recording, tau_raw: np.ndarray, rate: float,
             window_s: float) -> rigid.Samples:
    q, v = sig.smooth(rec.q, rate, window_s=window_s), sig.smooth(rec.v, rate, window_s=window_s)
    a = sig.smooth(rec.v, rate, deriv=1, window_s=window_s)
    tau = sig.smooth(tau_raw, rate, window_s=window_s)
    return rigid.Samples(q, v, a, tau, rigid.regressor(leg, q, v, a),
                         rigid.passive_unit(subject, q, v))


def _check_claims(rec: Recording, where) -> None:
    for i, b in enumerate(rec.blocks):
        for k, key in enumerate(b.excites):
            if key == DELAY_KEY:
                continue
            try:
                SUBJECT[key]
            except (KeyError, ValueError):
                raise ConfigError(where, f"blocks[{i}].excites[{k}]",
                                  f"block {b.name!r}: {key!r} is not a subject key") from None


def _refuse_uninformed(rec: Recording, where, names: tuple[str, ...], *, motors: bool) -> None:
    """A key a block claims, that this stage estimates, which the block cannot have excited:
    the rigid body's from a block that is not a motors block or that left the hip or the knee
    still; a muscle's from a block that does not stimulate it (T_f, T_r: from a fatigue block
    only). A person who answers little (a muscle that hardly tires: its T_r barely shows) is
    not a protocol's fault: that estimate keeps its prior and says so, the recording is not
    refused."""
    for i, b in enumerate(rec.blocks):
        for key in b.excites:
            if key not in names:
                continue
            if motors:
                q = rec.q[b.mask(rec.t)]
                moved = len(q) > 1 and bool(np.all(np.ptp(q[:, :2], axis=0) >= MIN_MOTION_RAD))
                informed = b.kind == "motors" and moved
            else:
                g, f = key.split(".")[1:]
                u = rec.u[b.mask(rec.t), FES_INDEX[FES_MUSCLES.index(g)]]
                informed = (bool(np.any(u > 0)) and (f in ("tau_max_Nm", "T_act_s")
                                                     or b.kind == "fatigue"))
            if not informed:
                raise ConfigError(where, f"blocks[{i}].excites", f"block {b.name!r} claims to "
                                  f"excite {key}, but the recording carries no information on "
                                  f"it there: the protocol did not excite what it claims")


def _rigid_estimates(subject: Subject, rb: rigid.RigidResult, se: np.ndarray) -> list[Estimate]:
    out = []
    names = list(rb.fit.names)
    for j, key in enumerate(names):
        ok = bool(rb.fit.free[j])
        note = "" if ok else f"relative standard error above {REL_SE_RIGID:g}: the prior kept"
        if key.endswith("inertia_kgm2"):
            note = ("sagittal COM inertia: reported, not a subject-file key" +
                    ("" if ok else "; " + note))
        out.append(Estimate(key, UNITS[key.rsplit(".", 1)[1]], float(rb.fit.prior[j]),
                            float(rb.fit.estimate[j]), float(se[j]), ok, note))
    if subject.model is None:
        for seg in SEGMENTS:
            j = names.index(f"segments.{seg}.mass_kg")
            exo = subject.exoskeleton.mass_of(seg)
            out.append(Estimate(f"links.{seg}.mass_kg", "kg", float(rb.fit.prior[j]) + exo,
                                float(rb.fit.estimate[j]) + exo, float(se[j]),
                                bool(rb.fit.free[j]), f"body segment + device part {exo:g} kg"))
    else:
        for seg in SEGMENTS:
            out.append(Estimate(f"segments.{seg}.mass_kg", "kg", None, float("nan"), None, False,
                                rb.notes[0] if rb.notes else "[model] subject"))
    if not subject.passive.enabled:
        out.append(Estimate("passive.scale", "1", subject.passive.scale, subject.passive.scale,
                            None, False, "passive.enabled = false"))
    return out


def _muscle_estimates(subject: Subject, mr, free: np.ndarray) -> list[Estimate]:
    out = []
    for i, g in enumerate(FES_MUSCLES):
        for k, f in enumerate(mus.FIELDS):
            prior = float(getattr(subject.muscles[g], f))
            key = f"muscles.{g}.{f}"
            if mr is None or not free[i, k]:
                why = ("no stimulation of it in the recording" if k < 2 else
                       "no fatigue block stimulating it")
                out.append(Estimate(key, UNITS[f], prior, prior, None, False, why + "; prior kept"))
                continue
            j = list(mr.fit.names).index(key)
            ok = bool(mr.fit.free[j])
            out.append(Estimate(key, UNITS[f], prior, float(mr.fit.estimate[j]),
                                float(mr.fit.std_error[j]), ok, "" if ok else
                                f"relative standard error above {REL_SE_MUSCLE:g}: prior kept"))
    return out
