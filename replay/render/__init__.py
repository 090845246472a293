"""The render stage: buildings, the default avatar and its skinning, cameras and their
framing and lines of sight, contact shadows, colour keys, ground contact measured on the
skinned avatar, headless GL (the only home of pyrender and OpenGL), the renderer, video
writers and snapshots.

The package imports nothing heavy by itself; pyrender and OpenGL are imported lazily,
after :func:`replay.render.glcompat.select_backend`.
"""
