"""Stage 3, control: the reference, the error coordinates, the ZCBFs in every safety form, the MPC
problem as solver-agnostic casadi functions, and the controller (solvers from hneuro.solvers)."""
