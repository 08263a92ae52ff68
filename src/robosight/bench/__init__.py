"""Benchmarks: accuracy and speed tables against named baselines, measured in the same run.

Benchmarks are not tests: they print figures (ours, the baseline's, the ratio, machine and versions) and
never assert on timings.
"""
