"""Stage 2, the model: the subject's URDF, the leg (Pinocchio and its casadi twin), muscles,
activation, fatigue, actuation, the whole system, the true plant and its disturbance."""
