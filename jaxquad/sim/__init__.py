"""The closed loop over time: settings, the closed-loop field and control step, the scanned rollout,
the jitted Simulator and the metrics.
"""
