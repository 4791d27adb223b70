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
from typing import NamedTuple

import numpy as np

from .config import GearboxConfig
from .geometry import GearPairGeometry
from .lubricant import ViscosityLaw
from .mesh_stiffness import MeshStiffnessModel
from .units import IN, LBF_PER_IN, MICROINCH

__all__ = ["FrictionModel", "FrictionState"]

PATH_POINTS = 801  # roll distances at which mu(u) is tabulated along one pair's path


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


class _Path(NamedTuple):
    """One pair's path at one load (``FrictionModel._path``): roll distances u from A [m], the load
    share X_G, log10(3.17e8 X_G W / V_e^2) with W the normal load per face width [lb/in] and V_e
    the entraining velocity at 1 rad/s [in/s] (-inf where unloaded), log10 of the sliding
    velocity at 1 rad/s [in/s], and the loaded points' weights of a mean (1/count, else 0)."""

    u: np.ndarray
    xg: np.ndarray
    log_rest: np.ndarray
    log_vs: np.ndarray
    weights: np.ndarray


@dataclass
class FrictionModel:
    config: GearboxConfig
    geometry: GearPairGeometry
    stiffness: MeshStiffnessModel

    def __post_init__(self) -> None:
        self.viscosity = ViscosityLaw.from_config(self.config.lubricant)
        self._states: dict[tuple, FrictionState] = {}
        self._paths: dict[tuple, _Path] = {}

    def benedict_kelley(self, *, torque: float, speed: float, oil_temp_c: float,
                        points: int = PATH_POINTS) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
        """mu(u) along one pair's path: (u [m], mu, X_G), uncapped except mu >= 0."""
        path = self._path(torque, points)
        return path.u, self._mu(path, speed, oil_temp_c), path.xg

    def _mu(self, path: _Path, speed: float, oil_temp_c: float) -> np.ndarray:
        # V_s and V_e are the speed times their values at 1 rad/s: the law's logarithm is the path's
        # part (the load's less 2 log10 V_e at 1 rad/s) less log10 nu_0, 3 log10(speed) and log10 V_s
        # at 1 rad/s, V_s held at 1e-12 in/s or more
        ls = math.log10(speed)
        nu0_cp = self.viscosity.dynamic(oil_temp_c) * 1e3
        r_avg = self.config.friction.surface_roughness_m / MICROINCH
        c_r = 44.5 / (44.5 - r_avg)
        log_vs = np.maximum(path.log_vs + ls, -12.0)
        log_arg = np.subtract(path.log_rest - (math.log10(nu0_cp) + 2.0 * ls), log_vs, out=log_vs)
        return np.maximum(np.multiply(log_arg, 0.0127 * c_r, out=log_arg), 0.0, out=log_arg)

    def _path(self, torque: float, points: int) -> _Path:
        """What the law takes from the contact analysis and the geometry along one pair's path at
        ``torque``, the same at every speed and oil temperature (kept for the last few loads: a
        run-up asks for one load at every block)."""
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
            loaded = xg > 0
            with np.errstate(divide="ignore"):
                log_load = np.log10(3.17e8 * xg * w_n)
                log_rest = np.where(loaded, log_load - 2.0 * np.log10(np.abs(v_e) / IN), -np.inf)
                log_vs = np.log10(np.abs(v_s) / IN)
            path = _Path(u, xg, log_rest, log_vs, loaded / max(np.count_nonzero(loaded), 1))
            for a in (u, xg, log_rest, log_vs, path.weights):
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
        path = self._path(torque, PATH_POINTS)
        mu_u = self._mu(path, speed, oil_temp_c)
        capped = np.minimum(mu_u, f.mu_local_max, out=mu_u)
        mean = float(capped @ path.weights)  # (loaded_mean)
        return FrictionState("benedict_kelley", mean, f.evaluation == "local", path.u, capped)

    @staticmethod
    def _load_share(table, u) -> np.ndarray:
        """X_G(u) = N(u) / W of a pair at roll distance u from A."""
        return table.along_path(u, table.load) / table.total_load
