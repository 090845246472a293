"""replay: offline evacuation replay renderer.

Stages, lowest first (a stage never imports a higher one):

* motion core: quat -> skeleton -> bvh (bvh_channels, bvh_write) -> motion -> joins
* simulation logs: simlog (one module per format)
* animation: catalog -> animate -> metrics, export; scene (settings)
* pictures: building, avatar, skinning, camera -> glcompat -> render, video -> pipeline,
  snapshot
* cli (one module per command group)

Conventions: docs/conventions.md.
"""

__version__ = "0.1.0"
