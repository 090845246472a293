import numpy as np
import pytest

from replay.errors import MotionError
from replay.motion import quat
from replay.motion.skeleton import Clip, Skeleton


def chain(n=3):
    return Skeleton(
        names=[f"j{i}" for i in range(n)],
        parents=[-1] + list(range(n - 1)),
        offsets=np.tile([0.0, 1.0, 0.0], (n, 1)),
        channels=[("Xposition", "Yposition", "Zposition", "Zrotation", "Yrotation", "Xrotation")]
        + [("Zrotation", "Yrotation", "Xrotation")] * (n - 1),
    )


def test_clip_shapes_and_slicing():
    sk = chain()
    clip = Clip(sk, quat.identity((5, 3)), np.zeros((5, 3, 3)), 30)
    assert clip.frames == 5 and clip.duration == pytest.approx(4 / 30)
    assert clip[1:].frames == 4 and clip[[0, 2]].frames == 2
    assert clip.root_positions.shape == (5, 3)
    assert sk.index("j1") == 1


def test_bad_skeleton_and_clip_messages():
    with pytest.raises(MotionError, match="parents must list the root first"):
        Skeleton(names=["a", "b"], parents=[1, -1], offsets=np.zeros((2, 3)), channels=[(), ()])
    with pytest.raises(MotionError, match="disagree: 2 names"):
        Skeleton(names=["a", "b"], parents=[-1], offsets=np.zeros((2, 3)), channels=[(), ()])
    with pytest.raises(MotionError, match=r"shape \(F, 3, 4\)"):
        Clip(chain(), quat.identity((5, 2)), np.zeros((5, 2, 3)), 30)
    with pytest.raises(MotionError, match="fps must be a positive number"):
        Clip(chain(), quat.identity((5, 3)), np.zeros((5, 3, 3)), 0)
    with pytest.raises(MotionError, match="no joint named 'x'; joints: j0, j1, j2"):
        chain().index("x")
