"""How continuous a joined clip is at its seams, next to the same figures inside clips.

:func:`measure_join` reads a seam of a clip made by :func:`replay.motion.joins.join_seams`
(root steps, ground-speed changes, facing steps, joint angular-velocity steps); see
docs/motion.md. Conventions as in :mod:`replay.motion.kinematics`: lengths in clip
units, speeds in units per second, angles in degrees, angular velocity in rad/s.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import ArrayLike

from replay.errors import MotionError
from replay.motion.clips import resample
from replay.motion.joins import VELOCITY_WINDOW, _prepare, _window_frames
from replay.motion.kinematics import angular_velocity, heading
from replay.motion.skeleton import Clip


@dataclass(frozen=True)
class JoinMetrics:
    """Continuity of a joined clip at one seam, next to the same figures inside clips.

    "Seam" values are maxima over every estimate whose frames straddle a step the join
    made (from the seam frame through the end of its cross-fade), except
    ``speed_change_seam``: the two speed windows meet at a seam frame (the frame before
    the fade through its end); ``speed_change_straddling`` also counts windows that
    straddle a fade's edge, partly raw capture. "Inside" values are over the source clips
    when given, else over the rest of the joined clip. Lengths in clip units, speeds in
    units per second, angles in degrees, angular velocity in rad/s.
    """

    seam_frame: int
    transition_frames: int
    root_step_seam: float
    root_step_inside_max: float
    root_step_inside_median: float
    speed_before: float
    speed_after: float
    speed_change_seam: float
    speed_change_straddling: float
    speed_change_inside_median: float
    speed_change_inside_max: float
    mean_speed_before_seam: float
    facing_step_seam_deg: float
    facing_step_inside_max_deg: float
    angvel_step_seam: float
    angvel_step_seam_joint: str
    angvel_step_inside_max: float
    angvel_step_inside_joint: str

    @property
    def speed_change_ratio(self) -> float:
        """Seam speed change over the mean ground speed before the seam."""
        return self.speed_change_seam / max(self.mean_speed_before_seam, 1e-12)

    def as_dict(self) -> dict:
        return {**asdict(self), "speed_change_ratio": self.speed_change_ratio}


def measure_join(
    joined: Clip,
    seam_frame: int,
    *,
    transition_frames: int = 0,
    sources: Sequence[Clip] | None = None,
    window: float = VELOCITY_WINDOW,
    forward: ArrayLike | None = None,
    drop_tpose: bool = True,
) -> JoinMetrics:
    """Measure a seam of a joined clip (see :class:`JoinMetrics`, docs/motion.md).

    Parameters
    ----------
    joined : Clip
    seam_frame : int
        First frame of the joined clip that the next clip influences (``Seam.frame``).
    transition_frames : int
        Length of the cross-fade after ``seam_frame`` (``Seam.transition_frames``).
    sources : sequence of Clip, optional
        The clips either side of the seam, for the "inside" figures (T-pose frames
        dropped as by :func:`join` and resampled to ``joined.fps``). Without them the
        rest of ``joined`` serves.
    window : float
        Seconds over which ground speed is taken by finite differences either side of a
        frame (at least one frame): long enough to average single-frame mocap jitter.
    drop_tpose : bool
        Drop CMU T-pose frames from ``sources`` (as :func:`join` does).

    Notes
    -----
    * root step: distance the root moves between consecutive frames;
    * speed change at frame i: ``| |v_after(i)| - |v_before(i)| |``, ``v_before``
      (``v_after``) the ground-plane root velocity over ``window`` ending (starting) at
      frame i, so a step in speed at the seam shows in full;
    * facing step: heading change between consecutive frames;
    * angular-velocity step at frame i: ``|w(i+1) - w(i)|`` of a joint's local angular
      velocity ``w(i) = 2 log(q(i-1)^-1 q(i)) fps``, the largest over joints.
    """
    f, s, n = joined.frames, int(seam_frame), int(transition_frames)
    h = _window_frames(window, joined.fps)
    if not (1 <= s and s + n < f - h):
        raise MotionError(
            f"measure_join: seam frame {s} with a {n}-frame transition does "
            f"not leave {h} frames either side inside a {f}-frame clip"
        )
    series = _continuity(joined, h, forward)
    # A value is "at the seam" if the frames it reads straddle a step the join made ...
    near = {k: (x.at >= s - x.after) & (x.at <= s + n + x.before - 1) for k, x in series.items()}
    clear = {k: ~m for k, m in near.items()}
    straddling = series["speed"].pick(near["speed"]).max()
    # ... except speed, taken with the two windows meeting at each seam frame: windows
    # straddling a fade's edge mostly show the capture's own stride ripple (docs/motion.md).
    near["speed"] = (series["speed"].at >= s - 1) & (series["speed"].at <= s + n)
    seam = {k: x.pick(near[k]) for k, x in series.items()}
    if sources is None:
        inside = {k: x.pick(clear[k]) for k, x in series.items()}
        ground = joined.root_positions[:s, [0, 2]]
    else:
        clips = _prepare(list(sources), drop_tpose=drop_tpose, labels=None, minimum=1)
        clips = [resample(c, joined.fps) for c in clips]
        per = [_continuity(c, h, forward) for c in clips]
        inside = {k: _Series.join([p[k] for p in per]) for k in series}
        ground = clips[0].root_positions[:, [0, 2]]
    gr = joined.root_positions[:, [0, 2]]
    back = min(h, s - 1)
    names = joined.skeleton.names
    return JoinMetrics(
        seam_frame=s,
        transition_frames=n,
        root_step_seam=seam["root"].max(),
        root_step_inside_max=inside["root"].max(),
        root_step_inside_median=inside["root"].median(),
        speed_before=float(
            np.linalg.norm(gr[s - 1] - gr[s - 1 - back]) * joined.fps / back if back else 0.0
        ),
        speed_after=float(np.linalg.norm(gr[s + n + h] - gr[s + n]) * joined.fps / h),
        speed_change_seam=seam["speed"].max(),
        speed_change_straddling=straddling,
        speed_change_inside_median=inside["speed"].median(),
        speed_change_inside_max=inside["speed"].max(),
        mean_speed_before_seam=_mean(np.linalg.norm(np.diff(ground, axis=0), axis=1) * joined.fps),
        facing_step_seam_deg=seam["facing"].max(),
        facing_step_inside_max_deg=inside["facing"].max(),
        angvel_step_seam=seam["angvel"].max(),
        angvel_step_seam_joint=names[seam["angvel"].argmax_joint()],
        angvel_step_inside_max=inside["angvel"].max(),
        angvel_step_inside_joint=names[inside["angvel"].argmax_joint()],
    )


@dataclass(frozen=True)
class _Series:
    """One continuity figure per frame: ``values`` sit at frames ``at`` and read
    ``before`` frames back and ``after`` frames ahead; ``joint`` says whose it is."""

    values: np.ndarray
    at: np.ndarray
    before: int = 0
    after: int = 0
    joint: np.ndarray | None = None

    def pick(self, mask) -> _Series:
        return _Series(
            self.values[mask],
            self.at[mask],
            self.before,
            self.after,
            None if self.joint is None else self.joint[mask],
        )

    @staticmethod
    def join(parts) -> _Series:
        first = parts[0]
        joints = None if first.joint is None else np.concatenate([p.joint for p in parts])
        return _Series(
            np.concatenate([p.values for p in parts]),
            np.concatenate([p.at for p in parts]),
            first.before,
            first.after,
            joints,
        )

    # Empty series (clips too short for a window) read as 0 rather than failing.
    def max(self) -> float:
        return float(self.values.max()) if self.values.size else 0.0

    def median(self) -> float:
        return float(np.median(self.values)) if self.values.size else 0.0

    def argmax_joint(self) -> int:
        if self.joint is None or not self.values.size:
            return 0
        return int(self.joint[np.argmax(self.values)])


def _mean(values: np.ndarray) -> float:
    return float(values.mean()) if values.size else 0.0


def _continuity(clip: Clip, h: int, forward) -> dict[str, _Series]:
    """The per-frame continuity figures of a clip (see :func:`measure_join`)."""
    f = clip.frames
    frames = np.arange(f)
    root = clip.root_positions
    ground = root[:, [0, 2]]
    v_before = np.linalg.norm(ground[h : f - h] - ground[: max(f - 2 * h, 0)], axis=1)
    v_after = np.linalg.norm(ground[2 * h :] - ground[h : f - h], axis=1)
    yaw = np.degrees(np.abs(np.diff(heading(clip, forward=forward))))
    dw = np.linalg.norm(
        np.diff(angular_velocity(clip.rotations, fps=clip.fps), axis=0), axis=-1
    )  # (F - 2, J)
    joint = np.argmax(dw, axis=1) if dw.size else np.zeros(0, dtype=np.int64)
    return {
        "root": _Series(np.linalg.norm(np.diff(root, axis=0), axis=1), frames[1:], 1, 0),
        "speed": _Series(np.abs(v_after - v_before) * clip.fps / h, frames[h : f - h], h, h),
        "facing": _Series(yaw, frames[1:], 1, 0),
        "angvel": _Series(dw[np.arange(len(dw)), joint], frames[1:-1], 1, 1, joint),
    }
