"""Studying runs: building and judging an experiment, the paper's indexes,
the analysis of the closed loop, tuning verdicts and the paper report."""
