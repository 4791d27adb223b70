"""The gear pair's response to the bearing defects' forces (numpy/scipy/numba).

The model is linear, so the response to the defects' forces f(t) on the shafts adds to the LTV
response the stepper computes. It is computed on the model averaged over the mesh cycle (the
mean mesh stiffness and damping, with the averaged friction coupling: ``LTVModel.averaged_matrices``)

    M dq'' + C_avg dq' + K_avg dq = S f,    S: pinion fx, fy, gear fx, fy -> x_p, y_p, x_g, y_g

discretised exactly for a force linear between samples (first-order hold), so the response
needs no step size of its own. The mesh's variation about its mean then acts on the response as a
further force, -((k(t) - k_avg) g . dq + (c(t) - c_avg) g . dq') g, with k(t) and c(t) of the
pairs in contact in the block (its pair stiffness channels): it is added in ``PASSES`` fixed-point
passes. Against an independent integration of the whole LTV model with the same force, the
defect's part of the DTE is right to about 1 %, of the shafts' motion and the bearing forces to
0.1-1 % (the force linear between samples cannot follow a pair entering inside a sample
interval). What it leaves out: the variation of the friction coupling (the off-LOA motion the
friction passes to the other gear, ~1e-3 of the response) and any change of the contact state
the defect would cause. Its state carries across blocks and across
operating points (the same coordinates); the rigid SDOF model has rigid bearings and no response.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from scipy.linalg import expm

from .block import Block

__all__ = ["DefectResponse"]

_FORCE_DOF = (1, 3, 2, 4)  # pinion fx -> x_p, pinion fy -> y_p, gear fx -> x_g, gear fy -> y_g
_DOFS = np.array(_FORCE_DOF, dtype=np.int64)
_FORCES = ("pinion_bearing_fx", "pinion_bearing_fy", "gear_bearing_fx", "gear_bearing_fy")
_MOTION = ("pinion_x", "pinion_y", "gear_x", "gear_y")
PASSES = 1


@njit(cache=True, nogil=True)
def _respond(Phi, G0, G1, dofs, forces, first, k_t, c_t, mesh_k, mesh_c, g, z0, passes,
             out):  # pragma: no cover - compiled
    """The response to ``forces`` (4, n) on DOFs ``dofs`` held linearly between samples from ``first``
    (the previous sample's generalised force), then ``passes`` passes with the mesh's variation about
    its mean (k_t, c_t; empty: none) as a further force on g. out[k] = state at sample k; returns the
    final state and the last sample's generalised force."""
    n_state = Phi.shape[0]
    N = n_state // 2
    n = forces.shape[1]
    u = np.zeros((N, n))
    for j in range(dofs.size):
        for k in range(n):
            u[dofs[j], k] = forces[j, k]
    base = u.copy()
    total = passes + 1 if k_t.size else 1
    z = np.empty(n_state)
    nxt = np.empty(n_state)
    for p in range(total):
        z[:] = z0
        prev = first
        for k in range(n):
            for i in range(n_state):
                acc = 0.0
                for j in range(n_state):
                    acc += Phi[i, j] * z[j]
                for j in range(N):
                    acc += G0[i, j] * prev[j] + G1[i, j] * u[j, k]
                nxt[i] = acc
            z[:] = nxt
            for i in range(n_state):
                out[k, i] = z[i]
            prev = u[:, k]
        if p + 1 < total:  # the mesh's variation acting on this pass's response
            for k in range(n):
                d = 0.0
                dd = 0.0
                for i in range(N):
                    d += g[i] * out[k, i]
                    dd += g[i] * out[k, N + i]
                extra = (k_t[k] - mesh_k) * d + (c_t[k] - mesh_c) * dd
                for i in range(N):
                    u[i, k] = base[i, k] - g[i] * extra
    return z.copy(), u[:, n - 1].copy()


def _mesh_coefficients(block: Block, model) -> tuple[np.ndarray | None, np.ndarray | None]:
    """The mesh stiffness k(t) [N/m] and damping c(t) = c_d sum sqrt(k_i) [N s/m] (Eq. 8) of a block's
    samples, from its pair stiffness channels (None without them)."""
    pairs = [v for k, v in block.channels.items() if k.startswith("pair") and k.endswith("_stiffness")]
    if not pairs:
        return None, None
    k = np.stack(pairs)
    c_d = 2.0 * model.system.config.pair.mesh_damping_ratio * math.sqrt(model.system.J_e)
    return k.sum(axis=0), c_d * np.sqrt(k).sum(axis=0)


class DefectResponse:
    """State and discretisation of the averaged model's response to the defect forces."""

    def __init__(self, sample_rate: float) -> None:
        self.h = 1.0 / float(sample_rate)
        self._disc: dict[int, tuple] = {}
        self.z: np.ndarray | None = None
        self.u_last: np.ndarray | None = None

    def _discretise(self, model) -> tuple:
        key = id(model)
        if key not in self._disc:
            K, C = model.averaged_matrices()
            m = model.mass
            N = m.size
            A = np.zeros((2 * N, 2 * N))
            A[:N, N:] = np.eye(N)
            A[N:, :N] = -K / m[:, None]
            A[N:, N:] = -C / m[:, None]
            B = np.zeros((2 * N, N))  # generalised forces on the N elastic DOFs
            B[N:, :] = np.diag(1.0 / m)
            n = 2 * N
            aug = np.zeros((n + 2 * N, n + 2 * N))
            aug[:n, :n] = A * self.h
            aug[:n, n : n + N] = B * self.h
            aug[n : n + N, n + N :] = np.eye(N)
            E = expm(aug)
            Phi, gamma0, gamma1 = E[:n, :n], E[:n, n : n + N], E[:n, n + N :]
            self._disc[key] = (np.ascontiguousarray(Phi), np.ascontiguousarray(gamma0 - gamma1),
                               np.ascontiguousarray(gamma1), model, K[0, 0], C[0, 0])  # fmt: skip
            if len(self._disc) > 64:
                self._disc.pop(next(iter(self._disc)))
        return self._disc[key]

    @property
    def quiet(self) -> bool:
        """No response left to add (never excited, or decayed below 1e-18 m)."""
        return self.z is None or float(np.abs(self.z).max()) < 1e-18

    def reset(self) -> None:
        self.z = None
        self.u_last = None

    def apply(self, block: Block, forces: np.ndarray) -> Block:
        """``block`` with the response to ``forces`` (4, n) [N] added to its motion, DTE, mesh and
        bearing forces (the bearing force on the shaft includes the defect's own force)."""
        model = block.record.ltv_model if block.record is not None else None
        if model is None or model.n_dof < 5:
            return block
        Phi, G0, G1, model, mesh_k, mesh_c = self._discretise(model)
        N = model.n_dof
        if self.z is None:
            self.z = np.zeros(2 * N)
        n = block.n
        g = model.g
        k_t, c_t = _mesh_coefficients(block, model)
        none = np.zeros(0)
        first = np.zeros(N) if self.u_last is None else self.u_last  # the hold from the last block's force
        states = np.empty((n, 2 * N))
        self.z, self.u_last = _respond(Phi, G0, G1, _DOFS, np.ascontiguousarray(forces), first,
                                       none if k_t is None else k_t, none if c_t is None else c_t,
                                       mesh_k, mesh_c, g, self.z, PASSES, states)  # fmt: skip
        q, v = states[:, :N], states[:, N:]
        ch = dict(block.channels)
        d_delta, d_ddelta = q @ g, v @ g
        ch["dte"] = ch["dte"] + d_delta
        ch["dte_velocity"] = ch["dte_velocity"] + d_ddelta
        if k_t is None:
            k_t, c_t = mesh_k, mesh_c
        ch["mesh_normal_force"] = ch["mesh_normal_force"] + k_t * d_delta + c_t * d_ddelta
        a, b = model.system.split
        ch["pinion_angle"] = ch["pinion_angle"] + a * q[:, 0]
        ch["gear_angle"] = ch["gear_angle"] - b * q[:, 0]
        ch["pinion_speed"] = ch["pinion_speed"] + a * v[:, 0]
        ch["gear_speed"] = ch["gear_speed"] - b * v[:, 0]
        for j, (name, force) in enumerate(zip(_MOTION, _FORCES, strict=True)):
            dof = _FORCE_DOF[j]
            ch[name] = ch[name] + q[:, dof]
            ch[f"{name}_velocity"] = ch[f"{name}_velocity"] + v[:, dof]
            ch[force] = ch[force] - model.K_bear[dof] * q[:, dof] - model.C_bear[dof] * v[:, dof] + forces[j]
        return Block(t0=block.t0, sample_rate=block.sample_rate, channels=ch, sequence=block.sequence,
                     record=block.record)  # fmt: skip
