"""The command line and what it writes: commands, result directories and resuming, comparisons, tuning
studies, files and figures.
"""
