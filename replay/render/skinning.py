"""Skinning: posed vertices and normals for every agent at once.

Linear blend skinning (LBS) is one matrix product per frame for all agents: the rest
vertices, pre-multiplied by their weights, form a constant ``(V, 4J)`` matrix ``K`` with
``K[v, 4j + c] = w[v, j] * (x, y, z, 1)[v, c]``, and the skinning transforms of all agents
a dense ``(4J, 3A)`` matrix ``T``, so ``K @ T`` is every posed vertex, ``(V, A, 3)``.
``K`` has at most 4 of every J weights non-zero and is kept sparse (scipy CSR): see
docs/benchmarks.md for this against dense BLAS, blended matrices and a gather.

Dual-quaternion skinning (DQS) blends unit dual quaternions instead of matrices, which
keeps a twisted limb from collapsing (LBS's "candy wrapper"). Each vertex's blend is
sign-aligned to its heaviest influence (q and -q are one rotation, but their sum is not):
for heaviest joint d the sign of joint j depends on (agent, d, j) only, so the blend is
one sparse-times-dense product over (d, j) pairs. Vertices on a single joint move
rigidly under both methods; they are taken from the linear product.

Outputs are float32 ``(A, V, 3)`` views of a *vertex-major* buffer ``(V, A, 3)``:
``out.swapaxes(0, 1).reshape(-1, 3)`` is that buffer without a copy, and
:func:`vertex_major_faces` gives the faces that draw it as one mesh of all agents.

Conventions: quaternions w-x-y-z; global joint rotations ``(A, J, 4)`` and positions
``(A, J, 3)`` as :func:`replay.motion.kinematics.forward_kinematics` returns them, in the avatar's
units (metres); bind matrices are inverse rest globals ``(J, 4, 4)``.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse
from numpy.typing import ArrayLike

from replay.errors import MotionError
from replay.motion import quat
from replay.render.avatar import Avatar

METHODS = ("linear", "dual_quaternion")


def skinning_transforms(
    rotations: ArrayLike, positions: ArrayLike, bind_matrices: ArrayLike
) -> np.ndarray:
    """Global joint transforms times inverse bind, shape (..., J, 3, 4).

    Parameters
    ----------
    rotations : array_like, shape (..., J, 4)
        Global joint rotations (w-x-y-z).
    positions : array_like, shape (..., J, 3)
        Global joint positions.
    bind_matrices : array_like, shape (J, 4, 4)
        Inverse rest-pose global transforms.
    """
    rot = quat.to_matrix(np.asarray(rotations, dtype=np.float64))
    global_ = np.concatenate([rot, np.asarray(positions, dtype=np.float64)[..., None]], -1)
    bind = np.asarray(bind_matrices, dtype=np.float64)
    return global_[..., :3] @ bind[:, :3, :] + np.concatenate(
        [np.zeros(global_.shape[:-1] + (3,)), global_[..., 3:]], -1
    )


def vertex_major_faces(faces: ArrayLike, n_agents: int) -> np.ndarray:
    """Faces of ``n_agents`` copies of a mesh stored vertex-major, shape (A * Fc, 3).

    Vertex v of agent a is row ``v * n_agents + a`` of the skinned buffer.
    """
    faces = np.asarray(faces, dtype=np.int64)
    agents = np.arange(n_agents, dtype=np.int64)[:, None, None]
    return (faces[None] * n_agents + agents).reshape(-1, 3).astype(np.int32)


class Skinner:
    """Skins one avatar for many agents; the constant parts are prepared once.

    Parameters
    ----------
    avatar : replay.render.avatar.Avatar
        Anything with ``vertices`` (V, 3), ``normals`` (V, 3), ``weights`` (V, J),
        ``joints``/``joint_weights`` (V, 4) and ``bind_matrices`` (J, 4, 4).
    method : {"linear", "dual_quaternion"}, keyword-only
    unit_normals : bool, keyword-only
        Rescale LBS normals to unit length (blending rotations shortens them near
        joints). A renderer whose shader normalises anyway may skip this cost.
    """

    def __init__(self, avatar: Avatar, *, method: str = "linear", unit_normals: bool = True):
        self.unit_normals = unit_normals
        if method not in METHODS:
            raise MotionError(
                f"skinning method must be one of {', '.join(METHODS)}, got {method!r}"
            )
        self.method = method
        self.vertices = np.asarray(avatar.vertices, dtype=np.float64)
        self.normals = np.asarray(avatar.normals, dtype=np.float64)
        weights = np.asarray(avatar.weights, dtype=np.float64)
        self.bind = np.asarray(avatar.bind_matrices, dtype=np.float64)
        self.n_vertices, self.n_joints = weights.shape
        if self.bind.shape != (self.n_joints, 4, 4) or self.vertices.shape != (self.n_vertices, 3):
            raise MotionError(
                f"avatar arrays disagree: weights {weights.shape}, vertices "
                f"{self.vertices.shape}, bind matrices {self.bind.shape}"
            )
        homogeneous = np.concatenate([self.vertices, np.ones((self.n_vertices, 1))], 1)
        # At most 4 of J weights are non-zero, so K is stored sparse: the same single
        # product, measured 4.6x faster than dense BLAS for the default avatar.
        self._k = _premultiplied(weights, homogeneous)
        self._kn = _premultiplied(weights, self.normals)
        if method == "dual_quaternion":
            self._prepare_dq(np.asarray(avatar.joints), np.asarray(avatar.joint_weights))

    # ------------------------------------------------------------------ public
    def __call__(
        self, rotations: np.ndarray, positions: np.ndarray, *, normals: bool = True
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Posed vertices and unit normals, each (A, V, 3) float32 (see module doc).

        Parameters
        ----------
        rotations : array_like, shape (A, J, 4) or (J, 4)
            Global joint rotations, w-x-y-z.
        positions : array_like, shape (A, J, 3) or (J, 3)
            Global joint positions in metres.
        normals : bool, keyword-only
            Also skin the normals (None is returned in their place otherwise).

        Returns
        -------
        vertices, normals : ndarray, shape (A, V, 3) or (V, 3) for one pose
        """
        rot, pos, single = self._check(rotations, positions)
        if self.method == "linear":
            v, n = self._linear(skinning_transforms(rot, pos, self.bind), normals)
        else:
            v, n = self._dual_quaternion(rot, pos, normals)
        if single:
            return v[0], None if n is None else n[0]
        return v, n

    def from_matrices(
        self, matrices: ArrayLike, *, normals: bool = True
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """As calling the skinner, with global joint transforms (A, J, 4, 4) or (J, 4, 4).

        The transforms must be rigid (rotation and translation), as forward kinematics
        gives them; their rotations become quaternions for either method.
        """
        m = np.asarray(matrices, dtype=np.float64)
        if m.shape[-2:] != (4, 4) or m.ndim not in (3, 4):
            raise MotionError(
                f"skinning expects global joint matrices (A, {self.n_joints}, 4, 4), got {m.shape}"
            )
        return self(quat.from_matrix(m[..., :3, :3]), m[..., :3, 3], normals=normals)

    # ------------------------------------------------------------------ LBS
    def _linear(self, transforms, with_normals: bool, *, unit: bool | None = None):
        """``transforms`` (A, J, 3, 4) -> vertices, normals (A, V, 3)."""
        a = transforms.shape[0]
        # Rows (joint, homogeneous coordinate), columns (agent, output axis).
        t = transforms.astype(np.float32).transpose(1, 3, 0, 2).reshape(self.n_joints, 4, 3 * a)
        vertices = (self._k @ t.reshape(4 * self.n_joints, 3 * a)).reshape(-1, a, 3)
        if not with_normals:
            return vertices.swapaxes(0, 1), None
        r = np.ascontiguousarray(t[:, :3]).reshape(3 * self.n_joints, 3 * a)
        normals = (self._kn @ r).reshape(-1, a, 3)
        if self.unit_normals if unit is None else unit:
            flat = normals.reshape(-1, 3)
            length = np.sqrt(flat[:, 0] ** 2 + flat[:, 1] ** 2 + flat[:, 2] ** 2)
            flat /= np.maximum(length, 1e-12)[:, None]
        return vertices.swapaxes(0, 1), normals.swapaxes(0, 1)

    # ------------------------------------------------------------------ DQS
    def _prepare_dq(self, joints, joint_weights):
        # A vertex on one joint moves rigidly with it, the same in LBS and DQS: only the
        # blended ones (42 % of the default avatar) take the dual-quaternion path.
        self._mixed = np.flatnonzero((joint_weights > 0).sum(axis=1) > 1)
        joints, joint_weights = joints[self._mixed], joint_weights[self._mixed]
        self._dominant, dom_index = np.unique(joints[:, 0], return_inverse=True)
        rows = np.repeat(np.arange(len(joints)), joints.shape[1])
        cols = (dom_index[:, None] * self.n_joints + joints).ravel()
        w = joint_weights.astype(np.float64).ravel()
        keep = w > 0
        self._blend = scipy.sparse.csr_matrix(
            (w[keep], (rows[keep], cols[keep])),
            shape=(len(joints), len(self._dominant) * self.n_joints),
            dtype=np.float32,
        )
        self._bind_q = quat.from_matrix(self.bind[:, :3, :3])
        self._bind_t = self.bind[:, :3, 3]
        self._mixed_v = self.vertices[self._mixed].astype(np.float32)
        self._mixed_n = self.normals[self._mixed].astype(np.float32)

    def _dual_quaternion(self, rot, pos, with_normals: bool):
        vertices, normals = self._linear(
            skinning_transforms(rot, pos, self.bind), with_normals, unit=False
        )
        # Skinning transform per joint as a unit dual quaternion (real, dual).
        real = quat.mul(rot, self._bind_q)
        trans = pos + quat.apply(rot, self._bind_t)
        dual = 0.5 * quat.mul(np.concatenate([np.zeros(trans.shape[:-1] + (1,)), trans], -1), real)
        dq = np.concatenate([real, dual], -1)  # (A, J, 8)
        # Sign of joint j in the blend of a vertex whose heaviest joint is d.
        sign = np.sign(np.einsum("ajk,adk->adj", real, real[:, self._dominant]))
        sign[sign == 0] = 1.0
        table = (sign[..., None] * dq[:, None]).astype(np.float32)  # (A, D, J, 8)
        a = table.shape[0]
        # Columns (component, agent): each component comes out as a contiguous (V, A).
        table = table.transpose(1, 2, 3, 0).reshape(-1, 8 * a)
        blended = np.asarray(self._blend @ table).reshape(len(self._mixed), 8, a)
        mixed_v, mixed_n = _apply_dq(
            blended.transpose(1, 0, 2), self._mixed_v, self._mixed_n if with_normals else None
        )
        # Written into the vertex-major buffers the (A, V, 3) results are views of.
        vertices.swapaxes(0, 1)[self._mixed] = mixed_v
        if with_normals:
            normals.swapaxes(0, 1)[self._mixed] = mixed_n
        return vertices, normals

    # ------------------------------------------------------------------ checks
    def _check(self, rotations, positions):
        rot = np.asarray(rotations, dtype=np.float64)
        pos = np.asarray(positions, dtype=np.float64)
        single = rot.ndim == 2
        rot, pos = (rot[None], pos[None]) if single else (rot, pos)
        j = self.n_joints
        if rot.ndim != 3 or rot.shape[1:] != (j, 4) or pos.shape != rot.shape[:2] + (3,):
            raise MotionError(
                f"skinning expects rotations (A, {j}, 4) and positions "
                f"(A, {j}, 3) for this avatar's {j} joints, got "
                f"{np.shape(rotations)} and {np.shape(positions)}"
            )
        return rot, pos, single


def _premultiplied(weights, values) -> scipy.sparse.csr_matrix:
    """``K[v, C j + c] = weights[v, j] * values[v, c]`` as a sparse (V, C J) float32."""
    rows, joints = np.nonzero(weights)
    c = values.shape[1]
    data = (weights[rows, joints][:, None] * values[rows]).ravel()
    cols = (joints[:, None] * c + np.arange(c)).ravel()
    return scipy.sparse.csr_matrix(
        (data.astype(np.float32), (np.repeat(rows, c), cols)),
        shape=(weights.shape[0], c * weights.shape[1]),
    )


def _apply_dq(blended, vertices, normals):
    """Blended dual quaternions, components first (8, V, A), applied to rest points and
    normals (V, 3) or None; returns posed vertices and normals, (V, A, 3) each."""
    w, x, y, z, dw, dx, dy, dz = blended
    inv = 1.0 / np.maximum(np.sqrt(w * w + x * x + y * y + z * z), 1e-12)
    w, x, y, z, dw, dx, dy, dz = (c * inv for c in (w, x, y, z, dw, dx, dy, dz))
    # Translation 2 (w d - dw r + r x d), then rotation p + 2 r x (r x p + w p).
    t = (
        2.0 * (w * dx - dw * x + y * dz - z * dy),
        2.0 * (w * dy - dw * y + z * dx - x * dz),
        2.0 * (w * dz - dw * z + x * dy - y * dx),
    )
    posed = _rotate((w, x, y, z), vertices, t)
    return posed, None if normals is None else _rotate((w, x, y, z), normals)


def _rotate(q, points, translation=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Rotate rest ``points`` (V, 3) by per-(vertex, agent) unit quaternions, (V, A, 3)."""
    w, x, y, z = q
    px, py, pz = (points[:, k, None] for k in range(3))
    cx = y * pz - z * py + w * px  # r x p + w p
    cy = z * px - x * pz + w * py
    cz = x * py - y * px + w * pz
    out = np.empty(w.shape + (3,), dtype=np.float32)
    out[..., 0] = px + 2.0 * (y * cz - z * cy) + translation[0]
    out[..., 1] = py + 2.0 * (z * cx - x * cz) + translation[1]
    out[..., 2] = pz + 2.0 * (x * cy - y * cx) + translation[2]
    return out
