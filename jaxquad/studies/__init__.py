"""Batched studies on typed objects: dispersions and sampling, Monte Carlo, comparisons, statistics and
gain tuning (no files, no scenario dicts).
"""
