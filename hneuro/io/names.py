"""The project's vocabulary: the names of joints, segments, muscles, actuators and options.

Everything that is indexed by a name is indexed by one of these tuples, in this order (the
paper's). They live here, below every other stage, so that configuration files are validated
against the same names the model and the controller use; the numeric layout of the state and
input vectors built on them is :mod:`hneuro.model.layout`.
"""

from __future__ import annotations

JOINTS = ("hip", "knee", "ankle")
SEGMENTS = ("thigh", "shank", "foot")
FES_MUSCLES = ("kf", "ke", "pf", "df")  # knee flexors, knee extensors, plantar-, dorsiflexors
ANKLE_MUSCLES = ("pf", "df")  # the muscles whose fatigue the ZCBFs (31)-(34) guard
MOTORS = ("hm", "km")  # hip and knee motor
ACTUATORS = ("hm", "kf", "ke", "km", "pf", "df")  # the paper's input order
AXES = ("x", "y", "z", "-x", "-y", "-z")
# the paper's three, then the three that keep its robust margin without costing feasibility
SAFETY_FORMS = ("robust", "nominal", "euclidean", "robust-relaxed", "robust-tunable", "discrete")
PAPER_FORMS = SAFETY_FORMS[:3]
SOLVERS = ("ipopt", "rti")
# A campaign's controller models of one person: the subject file as written, a model identified
# from a calibration run on the person, and the person's own numbers.
CONTROLLER_MODELS = ("nominal", "identified", "oracle")
# What the controller estimates a, μ and the person's parameters with (hneuro.control.estimator,
# hneuro.control.ekf): its own model run open loop from the inputs sent, or an extended Kalman
# filter on the measured motion.
ESTIMATORS = ("open-loop", "ekf")
# The person's numbers the EKF estimates, as log-ratios to the subject file's: each FES muscle's
# peak torque, the leg links' masses, the passive torque, the ankle muscles' fatigue and
# recovery times.
ESTIMATED_PARAMETERS = (*(f"tau_max_{g}" for g in FES_MUSCLES), "mass", "passive",
                        *(f"T_f_{g}" for g in ANKLE_MUSCLES),
                        *(f"T_r_{g}" for g in ANKLE_MUSCLES))
# What a run reports the estimator's coverage of: the guarded μ, then those numbers.
ESTIMATED_QUANTITIES = (*(f"mu_{g}" for g in ANKLE_MUSCLES), *ESTIMATED_PARAMETERS)

# What a clinician reads, for every code above: figures, printed summaries and reports say these
# words, never the codes (which stay the keys of files and columns). One table, so a figure and
# the summary beside it cannot name the same actuator differently.
CLINICAL_LABELS: dict[str, str] = {
    # actuators (ACTUATORS)
    "hm": "hip motor",
    "kf": "knee flexors (FES)",
    "ke": "knee extensors (FES)",
    "km": "knee motor",
    "pf": "plantarflexors (FES)",
    "df": "dorsiflexors (FES)",
    # joints (JOINTS)
    "hip": "hip",
    "knee": "knee",
    "ankle": "ankle",
    # safety forms (SAFETY_FORMS)
    "robust": "robust ZCBF",
    "nominal": "nominal ZCBF",
    "euclidean": "distance constraint (no ZCBF)",
    "robust-relaxed": "robust ZCBF, optimal-decay relaxed",
    "robust-tunable": "robust ZCBF, tunable margin",
    "discrete": "discrete-time CBF",
    # solvers (SOLVERS)
    "ipopt": "Ipopt",
    "rti": "real-time SQP (RTI)",
}


def clinical_label(code: str) -> str:
    """The words for ``code`` (:data:`CLINICAL_LABELS`); a code the table lacks (a newer
    option read from an old folder's neighbour) is shown as it is rather than failing a
    figure."""
    return CLINICAL_LABELS.get(code, code)
# How the simulated device's plant feels the controller's computation ([controller] latency;
# a number [s] is the third way, hneuro.sim.closedloop)
LATENCY_MODES = ("none", "measured")
