"""Stage 5 beside the campaigns, the studies: the paper's Section V experiment (``hneuro
paper``), the bench (``hneuro bench``) and its peers (acados, do-mpc). They drive the closed loop
of :mod:`hneuro.sim`; nothing below imports them."""
