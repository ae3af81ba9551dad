"""Model-based design from the controllers' model: the linearisation
(:mod:`.linearize`), the discrete LQR (:mod:`.lqr`) and the condensed
constrained MPC (:mod:`.mpc`), and the config checks they need
(:mod:`.checks`).  Everything here runs at configuration time, in Python;
the laws themselves are csrc/ctrl_lqr.c and csrc/ctrl_mpc.c.

Imports only :mod:`furuta_rt.core` and numpy (the controller registry
imports this package)."""
