"""replay: offline evacuation replay renderer.

Stages, lowest first (a stage never imports a higher one):
quat -> skeleton / bvh -> motion -> simlog -> (catalog, animate) -> (render) -> (video) -> cli
"""

__version__ = "0.1.0"
