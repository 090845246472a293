"""The animation stage: a motion catalog, the crowd schedule built from a log's tracks,
poses sampled from it, foot locking, ground contact, motion metrics and BVH export of
agents.

Imports the motion core and the simulation-log model, never the render stage.
"""
