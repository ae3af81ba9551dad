"""The engine: build a loop from a config, run it under a clock, judge it.

experiment (the one experiment path), metrics (the paper's indexes), swingup
(the swing-up run's clock), checks (the whole-config checks that need the
model, the controller and the backend), logs (the run log's format).
"""
