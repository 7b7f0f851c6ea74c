"""Scenario files to typed objects: the schema, reading and validating TOML, building a Setup,
dispersions and tuning problems.
"""
