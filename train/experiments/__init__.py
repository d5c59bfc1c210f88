"""Experiments made of trainings and comparisons: ``demo`` (the main job), ``sweep`` (a grid as Ray
Tune trials) and ``pareto`` (tracking against force over the reward's force weight)."""
