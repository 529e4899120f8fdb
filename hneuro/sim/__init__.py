"""Stage 4, simulation: the closed loop and its record, the modelling error omega and the theorem
checks, the paper experiment and the bench."""
