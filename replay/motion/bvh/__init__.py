"""BVH motion files: :mod:`.reader` parses, :mod:`.channels` converts channel values to
and from clips, :mod:`.writer` writes (docs/bvh.md)."""

from replay.motion.bvh.channels import channels_from_clip, clip_from_channels, has_tpose_frame
from replay.motion.bvh.reader import parse_bvh, read_bvh, read_bvh_channels
from replay.motion.bvh.writer import format_bvh, write_bvh

__all__ = [
    "channels_from_clip",
    "clip_from_channels",
    "format_bvh",
    "has_tpose_frame",
    "parse_bvh",
    "read_bvh",
    "read_bvh_channels",
    "write_bvh",
]
