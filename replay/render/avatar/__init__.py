"""The default avatar: a clean human figure built for any skeleton, with skin weights.

The figure is a mannequin made of smooth closed parts (torso, neck, head, upper arms,
forearms, hands, thighs, shins, feet) placed on the skeleton's rest pose. Parts are found
from the skeleton's *shape*, not its joint names, so CMU, Mixamo-style and other humanoid
rigs all get a body: the highest leaf is the head, the path to it the spine, subtrees
branching from the spine's lowest quarter and reaching well below it are legs, long ones
branching from the rest are arms; on each limb the two longest consecutive bones after
the one leaving the spine are upper and lower limb. Toes give the forward
direction (a mirrored rig cannot be told apart otherwise). A skeleton that is not a
humanoid by these rules gets a capsule along every bone instead.

Skin weights are a smooth partition of unity *along* each part's bone chain: the joint
that drives the bone under a vertex gets weight 1, blended with the next bone's joint by
a smoothstep a little wider than the limb around each joint. Weights are >= 0, sum to 1
and never have more than 4 influences (in practice 2).

Conventions: metres (``scale`` metres per skeleton unit), the rest pose has identity
global rotations and its root at the origin; poses given to the skinning stage must use
the same units (multiply clip positions by ``Avatar.scale``). See docs/avatar.md.

The package: :mod:`~replay.render.avatar.figure` (the ``Avatar`` record, assembly, colours),
:mod:`~replay.render.avatar.rig` (skeleton analysis: head, spine, limbs, body frame),
:mod:`~replay.render.avatar.parts` (body parts and their skin weights),
:mod:`~replay.render.avatar.mesh` (mesh primitives: lofted tubes, capsules) and
:mod:`~replay.render.avatar.proportions` (part names and size tables).
"""

from replay.render.avatar.figure import (
    MAX_INFLUENCES,
    Avatar,
    default_avatar,
    default_colors,
)
from replay.render.avatar.proportions import PART_NAMES

__all__ = [
    "MAX_INFLUENCES",
    "PART_NAMES",
    "Avatar",
    "default_avatar",
    "default_colors",
]
