"""The ``Avatar`` record and its assembly: parts merged into one mesh, skin weights cut
to ``MAX_INFLUENCES`` per vertex, bind matrices, colours by part."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from replay.errors import MotionError, SceneError
from replay.motion import kinematics
from replay.motion.skeleton import Skeleton
from replay.render.avatar.parts import Piece, bone_parts, human_parts
from replay.render.avatar.proportions import PART_NAMES
from replay.render.avatar.rig import Rig, humanoid
from replay.render.normals import vertex_normals

MAX_INFLUENCES = 4  # skin weights kept per vertex


@dataclass(frozen=True, eq=False)
class Avatar:
    """A skinned mesh in its skeleton's rest pose.

    Attributes
    ----------
    skeleton : Skeleton
    vertices : ndarray, shape (V, 3)
        Rest-pose positions in metres (root joint at the origin).
    faces : ndarray of int32, shape (Fc, 3)
        Counter-clockwise seen from outside.
    normals : ndarray, shape (V, 3)
        Unit vertex normals.
    weights : ndarray of float32, shape (V, J)
        Dense skin weights, rows >= 0 summing to 1, at most 4 non-zero per row.
    joints, joint_weights : ndarray of int32 / float32, shape (V, 4)
        The same weights as (joint index, weight) pairs, heaviest first, zero-padded.
    bind_matrices : ndarray, shape (J, 4, 4)
        Inverse rest-pose global transforms (world to joint space).
    parts : ndarray of int8, shape (V,)
        Index into ``PART_NAMES`` per vertex (for colouring).
    scale : float
        Metres per skeleton unit used to build it.
    """

    skeleton: Skeleton
    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray
    weights: np.ndarray
    joints: np.ndarray
    joint_weights: np.ndarray
    bind_matrices: np.ndarray
    parts: np.ndarray
    scale: float

    @property
    def n_vertices(self) -> int:
        return self.vertices.shape[0]


def default_avatar(skeleton: Skeleton, *, scale: float | None = None) -> Avatar:
    """Build the default figure for ``skeleton``.

    Parameters
    ----------
    skeleton : Skeleton
    scale : float, optional, keyword-only
        Metres per skeleton unit; by default detected from the rest height
        (:func:`replay.motion.kinematics.detect_units`: CMU files come out at 0.0564).

    Returns
    -------
    Avatar
    """
    scale = _scale(skeleton, scale)
    rig = Rig(skeleton, scale)
    body = humanoid(rig)
    pieces = human_parts(rig, body) if body is not None else bone_parts(rig, rig.segments)
    vertices, faces, parts, weights = _merge(pieces, len(skeleton))
    joints, joint_weights, dense = _influences(weights)
    bind = np.tile(np.eye(4), (len(skeleton), 1, 1))
    bind[:, :3, 3] = -rig.pos[: len(skeleton)]
    return Avatar(
        skeleton,
        vertices,
        faces,
        vertex_normals(vertices, faces).astype(np.float64),
        dense,
        joints,
        joint_weights,
        bind,
        parts,
        scale,
    )


def _scale(skeleton: Skeleton, scale) -> float:
    if len(skeleton) == 0:
        raise MotionError("cannot build an avatar for a skeleton without joints")
    height = kinematics.rest_height(skeleton)
    if scale is None:
        found = kinematics.detect_units(height)
        if found is None:
            raise SceneError(
                f"cannot tell the skeleton's units from its rest height "
                f"{height:.4g}; give the avatar a scale (metres per unit)"
            )
        return float(found[1])
    if not (np.isfinite(scale) and scale > 0):
        raise SceneError(
            f"avatar scale must be a positive number of metres per unit, got {scale!r}"
        )
    if height * scale <= 0:
        raise MotionError(
            "cannot build an avatar: every joint of the rest pose is at the same point"
        )
    return float(scale)


def default_colors(
    avatar: Avatar,
    *,
    shirt: tuple[int, int, int] = (70, 110, 180),
    trousers: tuple[int, int, int] = (55, 60, 75),
    skin: tuple[int, int, int] = (224, 182, 150),
    shoes: tuple[int, int, int] = (40, 36, 34),
    hair: tuple[int, int, int] = (62, 46, 36),
) -> np.ndarray:
    """Per-vertex RGBA colours, shape (V, 4) uint8: clothes by part."""
    by_part = {
        "torso": shirt,
        "upper_arm": shirt,
        "forearm": skin,
        "neck": skin,
        "head": skin,
        "hand": skin,
        "thigh": trousers,
        "shin": trousers,
        "foot": shoes,
        "bone": shirt,
        "hair": hair,
        "pelvis": trousers,
    }
    table = np.array([(*by_part[name], 255) for name in PART_NAMES], dtype=np.uint8)
    return table[avatar.parts]


def _merge(pieces: list[Piece], n_joints: int):
    if not pieces:
        raise MotionError("cannot build an avatar: the skeleton has no bone longer than zero")
    offsets = np.cumsum([0] + [len(p.vertices) for p in pieces])
    vertices = np.concatenate([p.vertices for p in pieces])
    faces = np.concatenate([p.faces + o for p, o in zip(pieces, offsets, strict=False)])
    parts = np.concatenate(
        [
            np.full(len(p.vertices), PART_NAMES.index(p.part), np.int8)
            if p.labels is None
            else p.labels.astype(np.int8)
            for p in pieces
        ]
    )
    weights = np.concatenate([p.weights for p in pieces]).reshape(-1, n_joints)
    return vertices, faces.astype(np.int32), parts, weights


def _influences(weights):
    """Top ``MAX_INFLUENCES`` weights per vertex, renormalised: (joints, weights, dense)."""
    w = np.where(weights > 1e-6, weights, 0.0)
    top = np.argsort(-w, axis=1, kind="stable")[:, :MAX_INFLUENCES]
    tw = np.take_along_axis(w, top, axis=1)
    tw /= tw.sum(axis=1, keepdims=True)
    dense = np.zeros_like(w)
    np.put_along_axis(dense, top, tw, axis=1)
    return top.astype(np.int32), tw.astype(np.float32), dense.astype(np.float32)
