"""replay: offline evacuation replay renderer.

Stages, one folder each, lowest first (a stage never imports a higher one;
tests/test_layers.py checks it):

* ``motion/``: the motion core -- quat, skeleton, kinematics, clips, joins, seams, ik,
  curves, ``bvh/``
* ``simlog/``: simulation logs read into Tracks (one module per format, ``native/``; rows,
  the text table scanner, derived actions), and the openings agents leave and arrive by
  and the area they walk (``exits``)
* ``animation/``: catalog -> timeline, schedule (poses), footlock, ground contact,
  metrics, export
* ``render/``: building, ``avatar/``, skinning, normals, camera, rider, framing, occlusion,
  shadows, legend, ground_contact, glcompat -> renderer, video, segments, snapshot,
  overlay (with density)
* then ``scene`` (settings), ``pipeline`` (a scene to frames), ``parallel`` and
  ``cluster`` (one render over worker processes or a Dask cluster), ``explain`` (one
  agent explained), ``view/`` (the viewer's server) and ``cli/`` (one module per command
  group); ``errors``, ``limits`` and ``files`` serve every stage.

Conventions: docs/conventions.md.
"""

__version__ = "0.1.0"
