"""Sliding friction at the mesh: Coulomb and Benedict & Kelley (paper Eq. 22).

Benedict & Kelley's empirical law, in its original units (load per unit face width W
[lb/in], absolute viscosity nu_0 [cP], sliding and entraining velocities V_s, V_e [in/s],
composite roughness R_avg [micro-inch]):

    mu = 0.0127 C_R log10(3.17e8 X_G W / (nu_0 V_s V_e^2)),   C_R = 44.5 / (44.5 - R_avg)

X_G W is the load of one pair per unit face width; here X_G(u) = N(u) / W comes from the
static loaded contact analysis of the configured pair. The law diverges where V_s -> 0
(the pitch point): local values are capped at ``mu_local_max`` and never negative. The
mesh-averaged coefficient (Table 3) is the mean of mu over the roll angle of the loaded
part of the path of contact.

All inputs and outputs are SI; the conversion to the law's units is internal.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .config import GearboxConfig
from .geometry import GearPairGeometry
from .lubricant import ViscosityLaw
from .mesh_stiffness import MeshStiffnessModel
from .units import IN, LBF_PER_IN, MICROINCH

__all__ = ["FrictionModel", "FrictionState"]


@dataclass(frozen=True)
class FrictionState:
    """The friction in force at one operating point.

    ``mu_mean`` is the Coulomb coefficient (constant law, or the B-K mesh average);
    ``local`` is True when mu(roll angle) is used directly, via ``mu_of_u``.
    """

    law: str
    mu_mean: float
    local: bool
    u: np.ndarray  # roll distance from A [m] where mu_of_u is tabulated
    mu_of_u: np.ndarray

    def mu_at(self, u) -> np.ndarray:
        """mu for pairs at roll distances u from A (beyond A and D: the value at the end)."""
        u = np.asarray(u, dtype=float)
        if not self.local:
            return np.full(u.shape, self.mu_mean)
        return np.interp(u, self.u, self.mu_of_u)


@dataclass
class FrictionModel:
    config: GearboxConfig
    geometry: GearPairGeometry
    stiffness: MeshStiffnessModel

    def __post_init__(self) -> None:
        self.viscosity = ViscosityLaw.from_config(self.config.lubricant)
        self._states: dict[tuple, FrictionState] = {}
        self._paths: dict[tuple, tuple] = {}

    def benedict_kelley(self, *, torque: float, speed: float, oil_temp_c: float,
                        points: int = 801) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
        """mu(u) along one pair's path: (u [m], mu, X_G), uncapped except mu >= 0."""
        u, xg, log_load, log_vs, log_ve = self._path(torque, points)
        # V_s and V_e are the speed times their values at 1 rad/s: the law's logarithm is the load's
        # part less the velocities' at 1 rad/s and 3 log10(speed), V_s held at 1e-12 in/s or more
        ls = np.log10(speed)
        nu0_cp = self.viscosity.dynamic(oil_temp_c) * 1e3
        r_avg = self.config.friction.surface_roughness_m / MICROINCH
        c_r = 44.5 / (44.5 - r_avg)
        log_arg = log_load - math.log10(nu0_cp) - np.maximum(log_vs + ls, -12.0) - 2.0 * (log_ve + ls)
        mu = np.where(xg > 0, np.maximum(0.0127 * c_r * log_arg, 0.0), 0.0)
        return u, mu, xg

    def _path(self, torque: float, points: int) -> tuple[np.ndarray, ...]:
        """(u [m], the load share X_G, and the logarithms the law takes that do not depend on the
        speed or the oil: log10(3.17e8 X_G W), W the normal load per face width [lb/in], and
        log10 of |V_s| and |V_e| [in/s] at 1 rad/s) along one pair's path at ``torque``: what the
        law takes from the contact analysis and the geometry, the same at every speed (kept for the
        last few loads: a run-up asks for one load at every block)."""
        key = (torque, points)
        path = self._paths.get(key)
        if path is None:
            end = self.stiffness.contact_end
            u = np.linspace(0.0, end, points)
            u[-1] = end * (1 - 1e-12)  # the one-sided limit inside contact at D
            table = self.stiffness.cycle_table(torque)
            xg = self._load_share(table, u)
            w_n = table.total_load / self.geometry.face_width / LBF_PER_IN
            _, _, v_s, v_e = self.geometry.surface_velocities(u, 1.0)
            with np.errstate(divide="ignore"):
                logs = np.log10(3.17e8 * xg * w_n), np.log10(np.abs(v_s) / IN), np.log10(np.abs(v_e) / IN)
            path = (u, xg, *logs)
            for a in path:
                a.flags.writeable = False  # (shared by every state at this load)
            if len(self._paths) >= 16:
                self._paths.clear()
            self._paths[key] = path
        return path

    def mean_mu(self, *, torque: float, speed: float, oil_temp_c: float) -> float:
        """Mesh-averaged Benedict-Kelley mu over the loaded roll angles (Table 3)."""
        _, mu, xg = self.benedict_kelley(torque=torque, speed=speed, oil_temp_c=oil_temp_c)
        return self.loaded_mean(mu, xg)

    def loaded_mean(self, mu: np.ndarray, load_share: np.ndarray) -> float:
        """Mean of the (capped) mu of ``benedict_kelley`` over the loaded roll angles."""
        # Uniform in u is uniform in roll angle (gamma = (L_XA + u) / r_bp).
        loaded = load_share > 0
        return float(np.mean(np.minimum(mu[loaded], self.config.friction.mu_local_max)))

    def state(self, *, torque: float, speed: float, oil_temp_c: float,
              law: str | None = None, mu: float | None = None) -> FrictionState:  # fmt: skip
        """Friction in force at an operating point; ``law``/``mu`` override the config (cached: the
        models of one operating point's fault keys share it)."""
        key = (torque, speed, oil_temp_c, law, mu)
        state = self._states.get(key)
        if state is None:
            state = self._state(torque=torque, speed=speed, oil_temp_c=oil_temp_c, law=law, mu=mu)
            self._remember(key, state)
        return state

    def seed(self, state: FrictionState, *, torque: float, speed: float, oil_temp_c: float,
             law: str | None = None, mu: float | None = None) -> None:  # fmt: skip
        """Take the state of an operating point computed elsewhere (a builder process), so that
        ``state`` with the same arguments returns it."""
        self._remember((torque, speed, oil_temp_c, law, mu), state)

    def _remember(self, key: tuple, state: FrictionState) -> None:
        if len(self._states) > 256:
            self._states.clear()
        self._states[key] = state

    def _state(self, *, torque: float, speed: float, oil_temp_c: float, law: str | None,
               mu: float | None) -> FrictionState:  # fmt: skip
        f = self.config.friction
        law = law or f.law
        empty = np.zeros(0)
        if law == "none":
            return FrictionState("none", 0.0, False, empty, empty)
        if law == "constant":
            return FrictionState("constant", f.mu if mu is None else mu, False, empty, empty)
        if law != "benedict_kelley":
            raise ValueError(f"friction law {law!r} is not one of none, constant, benedict_kelley")
        u, mu_u, xg = self.benedict_kelley(torque=torque, speed=speed, oil_temp_c=oil_temp_c)
        mean, local = self.loaded_mean(mu_u, xg), f.evaluation == "local"
        return FrictionState("benedict_kelley", mean, local, u, np.minimum(mu_u, f.mu_local_max))

    @staticmethod
    def _load_share(table, u) -> np.ndarray:
        """X_G(u) = N(u) / W of a pair at roll distance u from A."""
        return table.along_path(u, table.load) / table.total_load
