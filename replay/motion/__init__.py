"""The motion core: quaternions, skeletons and clips, forward kinematics, clip
operations, joins and their seams, BVH files.

numpy (and scipy) only; it knows nothing of simulations or rendering and is useful on its
own. Import the modules: ``from replay.motion.kinematics import quat, kinematics``.
"""
