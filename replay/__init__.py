"""replay: offline evacuation replay renderer.

Stages, one folder each, lowest first (a stage never imports a higher one;
tests/test_layers.py checks it):

* ``motion/``: the motion core -- quat, skeleton, kinematics, clips, joins, seams, ik,
  curves, ``bvh/``
* ``simlog/``: simulation logs read into Tracks (one module per format, ``native/``; rows,
  the text table scanner, derived actions, places: exits and walkable areas)
* ``animation/``: catalog -> schedule (poses), footlock, metrics, export
* ``render/``: building, ``avatar/``, skinning, normals, camera, glcompat -> renderer, video,
  segments, snapshot, overlay (with density)
* then ``scene`` (settings), ``pipeline`` (a scene to frames), ``parallel`` and
  ``cluster`` (one render over worker processes or a Dask cluster), ``explain`` (one
  agent explained), ``view/`` (the viewer's server) and ``cli/`` (one module per command
  group); ``errors``, ``limits`` and ``files`` serve every stage.

Conventions: docs/conventions.md.
"""

__version__ = "0.1.0"
