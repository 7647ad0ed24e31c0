"""Gait optimisation: multiple-shooting NLPs over the CPG's parameters, verified by simulation."""
