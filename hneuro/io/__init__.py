"""Stage 1, files: reading and validating configuration into dataclasses, every setting declared
once, the bundled examples, atomic files and the run-folder schema. Imports no Pinocchio, casadi
or ProxQP, so reading a file never loads the numerical stack."""
