"""Stage 4, simulation: the closed loop (build, configure, step loop) and its record, what the
device senses, the modelling error ω and the theorem checks, walking sessions."""
