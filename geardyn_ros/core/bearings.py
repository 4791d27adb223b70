"""Rolling-element bearings: kinematics, load zone and localised defects (numpy/scipy only).

Each shaft's support may be a rolling-element bearing (inner ring on the shaft, outer ring in
the housing). Its stiffness stays the support's configured one; its geometry gives

* the characteristic frequencies from the standard kinematic formulas, at the instantaneous
  shaft speed f_s (r = d cos(alpha) / D): FTF = f_s (1 - r) / 2, BPFO = Z f_s (1 - r) / 2,
  BPFI = Z f_s (1 + r) / 2, BSF = f_s D / (2 d) (1 - r^2);
* the load zone (Harris, Rolling Bearing Analysis, ch. 7): element j at angle phi from the load
  direction is compressed by delta(phi) = delta_r cos(phi) - c / 2 (c the radial clearance) and
  carries Q = K_n delta^1.5 while delta > 0. The Hertz constant K_n is set once so that the
  bearing's radial stiffness dF/d(delta_r) at the configuration's operating load equals the
  configured bearing stiffness; delta_r then follows the load of each operating point;
* what a localised defect does (McFadden & Smith, J. Sound Vib. 96, 1984; Sawalhi & Randall,
  MSSP 22, 2008): while an element crosses the defect, its contact loses up to h(t) of its
  geometry (a displacement excitation), so its load falls to K_n (delta - h)_+^1.5 and the
  bearing's force on the shaft changes by f = (Q(delta) - Q(delta - h)) e(phi), e the unit
  vector towards the element. The element follows the entry edge down (h = R - sqrt(R^2 - x^2),
  at most the defect's depth) and is thrown back at the exit edge within the last 5 % of the
  defect: a gradual entry and an abrupt exit, each a transient that rings the structure. The
  load zone modulates it: an outer-race defect at a fixed angle sees the same delta every pass;
  an inner-race defect turns with the shaft (modulation at the shaft rate); an element defect
  travels with the cage (at the cage rate), striking the outer and the inner race once each per
  spin revolution (2 x BSF);
* slip: the cage slips randomly against its kinematic speed (real bearings 1-2 %). Each element
  passage k starts at a kinematic passage count S_k = S_k-1 + 1 + xi_k, xi_k ~ N(0, slip)
  (clipped at 3 sigma), so the impacts are not periodic and the envelope spectrum's harmonics
  smear in proportion to their order. The xi are drawn in chunks of 256 passages keyed by
  (seed, bearing fault, chunk): the same seed gives the same impacts for any block partition.

Frames: the bearing's forces and directions are in the model frame (x along the LOA, y towards
the pinion centre); the pinion turns about +z, the gear about -z.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from scipy.optimize import brentq

from .config import BearingFault, BearingSpec, ConfigError

__all__ = ["BearingDefects", "BearingKinematics", "LoadZone", "characteristic_orders", "defect_profile"]

_PHI = np.linspace(-math.pi, math.pi, 4001)  # quadrature grid over the element angle
_CHUNK = 256
_EXIT = 0.05  # fraction of the defect over which the element is thrown back out
_STREAM_BEARING = 300


def characteristic_orders(bearing: BearingSpec) -> dict[str, float]:
    """FTF, BPFO, BPFI and BSF as multiples of the shaft speed (inner ring turning, outer fixed)."""
    d, D, Z = bearing.element_diameter_m, bearing.pitch_diameter_m, bearing.elements
    r = d * math.cos(bearing.contact_angle_rad) / D
    return {"ftf": 0.5 * (1 - r), "bpfo": 0.5 * Z * (1 - r), "bpfi": 0.5 * Z * (1 + r),
            "bsf": D / (2 * d) * (1 - r * r)}  # fmt: skip


@dataclass(frozen=True)
class BearingKinematics:
    """The characteristic frequencies of one bearing at a shaft speed."""

    bearing: BearingSpec

    @property
    def orders(self) -> dict[str, float]:
        return characteristic_orders(self.bearing)

    def frequencies(self, shaft_speed_rad_per_s: float) -> dict[str, float]:
        """FTF, BPFO, BPFI, BSF [Hz] at the shaft speed [rad/s]."""
        f_s = shaft_speed_rad_per_s / (2 * math.pi)
        return {k: v * f_s for k, v in self.orders.items()}


class LoadZone:
    """The static load distribution of a radially loaded bearing (Stribeck-Harris), with its Hertz
    constant K_n [N/m^1.5] fitted to the configured radial stiffness at a reference load."""

    def __init__(self, bearing: BearingSpec, stiffness: float, reference_load: float) -> None:
        self.bearing = bearing
        self.clearance = bearing.radial_clearance_m
        self.Z = bearing.elements
        if not reference_load > 0:
            raise ConfigError(
                "bearings: the configuration's operating point puts no load on the bearings, so their "
                "load zone is undefined; give operating_point.pinion_torque_n_m > 0"
            )
        ratio = reference_load / stiffness  # F / (dF/d delta_r): a function of delta_r alone
        lo = 0.5 * self.clearance * (1 + 1e-12) + 1e-15
        hi = lo + 10 * ratio + 1e-6
        delta_r = brentq(
            lambda dr: self._force(dr, 1.0) / self._stiffness(dr, 1.0) - ratio, lo, hi, xtol=1e-16
        )
        self.K_n = reference_load / self._force(delta_r, 1.0)
        self._cache: dict[float, float] = {}

    def _sums(self, delta_r: float, power: float, cos_power: int) -> float:
        dphi = _PHI[1] - _PHI[0]
        x = np.clip(delta_r * np.cos(_PHI) - 0.5 * self.clearance, 0.0, None)
        return float(self.Z / (2 * math.pi) * np.sum(x**power * np.cos(_PHI) ** cos_power) * dphi)

    def _force(self, delta_r: float, K_n: float) -> float:
        return K_n * self._sums(delta_r, 1.5, 1)

    def _stiffness(self, delta_r: float, K_n: float) -> float:
        return 1.5 * K_n * self._sums(delta_r, 0.5, 2)

    def delta_r(self, load: float) -> float:
        """Radial approach [m] of the rings under a radial load [N] (0 for no load)."""
        if load <= 0:
            return 0.0
        key = round(load, 6)
        if key not in self._cache:
            lo = 0.5 * self.clearance
            hi = lo + 1e-6
            while self._force(hi, self.K_n) < load:
                hi = lo + 2 * (hi - lo)
            self._cache[key] = brentq(lambda dr: self._force(dr, self.K_n) - load, lo, hi, xtol=1e-16)
            if len(self._cache) > 4096:
                self._cache.clear()
        return self._cache[key]

    def half_angle(self, load: float) -> float:
        """Half the angular extent of the load zone [rad] (pi/2 for no clearance)."""
        dr = self.delta_r(load)
        return 0.0 if dr <= 0 else math.acos(min(1.0, 0.5 * self.clearance / dr))

    def compression(self, phi: np.ndarray, load: float) -> np.ndarray:
        """Element compression delta(phi) [m] (negative: in the clearance, unloaded)."""
        return self.delta_r(load) * np.cos(phi) - 0.5 * self.clearance

    def element_load(self, phi: np.ndarray, load: float) -> np.ndarray:
        """Element load Q(phi) [N]."""
        return self.K_n * np.clip(self.compression(phi, load), 0.0, None) ** 1.5


@njit(cache=True, nogil=True)
def _lost(u, width, depth, radius):  # pragma: no cover - compiled
    """Geometry lost at position u (0 ... 1) across the defect (0 outside)."""
    if u < 0.0 or u >= 1.0:
        return 0.0
    bottom = min(depth, radius - math.sqrt(max(radius * radius - 0.25 * width * width, 0.0)))
    if u > 1.0 - _EXIT:
        c = math.cos(0.5 * math.pi * (u - (1.0 - _EXIT)) / _EXIT)
        return bottom * c * c
    x = min(min(u, 0.5) * width, radius)
    return min(depth, radius - math.sqrt(radius * radius - x * x))


@njit(cache=True, nogil=True)
def _passes(count, starts, w_count, width, depth, radius, out):  # pragma: no cover - compiled
    """out[k] = geometry lost at kinematic passage count count[k] (increasing) over the passages
    starting at ``starts`` (increasing), each ``w_count`` long."""
    j = 0
    for k in range(count.size):
        c = count[k]
        while j < starts.size and starts[j] + w_count <= c:
            j += 1
        h = 0.0
        i = j
        while i < starts.size and starts[i] <= c:
            h = max(h, _lost((c - starts[i]) / w_count, width, depth, radius))
            i += 1
        out[k] = h


def defect_profile(u: np.ndarray, width: float, depth: float, radius: float) -> np.ndarray:
    """Geometry lost h [m] at position u (0 ... 1) across a defect of ``width`` and ``depth`` [m]
    by an element of ``radius`` [m]: down the entry edge, along the bottom, and thrown back out
    over the last 5 % (0 outside 0 <= u < 1)."""
    u = np.ascontiguousarray(u, dtype=float)
    out = np.empty(u.size)
    _passes(u.ravel(), np.zeros(1), 1.0, width, depth, radius, out)
    return out.reshape(u.shape)


class _Passages:
    """Starts S_k of the element passages over one defect, in kinematic passage counts, with slip."""

    def __init__(self, seed: int, stream: int, slip: float) -> None:
        self.seed, self.stream, self.slip = int(seed), int(stream), float(slip)
        self._base = {0: 0.0}  # chunk -> sum of xi before it
        self._chunk: tuple[int, np.ndarray] | None = None

    def _xi(self, c: int) -> np.ndarray:
        if self._chunk is None or self._chunk[0] != c:
            rng = np.random.default_rng([self.seed, self.stream, c])
            xi = np.clip(rng.normal(0.0, self.slip, _CHUNK), -3 * self.slip, 3 * self.slip)
            self._chunk = (c, np.concatenate([[0.0], np.cumsum(xi)]))
        return self._chunk[1]

    def drift(self, k: int) -> float:
        """S_k - k: how far slip has moved passage k from its kinematic count (so far)."""
        return float(self.start(np.array([max(k, 0)]))[0] - max(k, 0))

    def start(self, k: np.ndarray) -> np.ndarray:
        """S_k for passages k >= 0 (increasing k expected: earlier chunks' sums are kept)."""
        k = np.asarray(k, dtype=np.int64)
        out = np.empty(k.shape)
        chunks, rest = np.divmod(k, _CHUNK)
        for c in np.unique(chunks):
            c = int(c)
            top = max(self._base)
            while top < c:  # the sums of the chunks before c, in order
                self._base[top + 1] = self._base[top] + self._xi(top)[-1]
                top += 1
            sel = chunks == c
            out[sel] = k[sel] + self._base[c] + self._xi(c)[rest[sel]]
        if len(self._base) > 64:
            for old in sorted(self._base)[:-8]:
                del self._base[old]
        return out


class _Defect:
    """One bearing fault's excitation state across blocks."""

    def __init__(
        self, fault: BearingFault, bearing: BearingSpec, seed: int, index: int, angle0: float
    ) -> None:
        self.fault, self.bearing = fault, bearing
        self.orders = characteristic_orders(bearing)
        self.passages = _Passages(seed, _STREAM_BEARING + index, bearing.slip)
        self.angle0 = angle0  # shaft angle when the fault was set (growth counts from there)
        d, D = bearing.element_diameter_m, bearing.pitch_diameter_m
        dc = d * math.cos(bearing.contact_angle_rad)
        Z = bearing.elements
        self.radius = 0.5 * d
        # passage counts per shaft radian, and the defect's width in passage counts per metre
        if fault.kind == "outer_race":
            self.rate, self.per_m = Z * self.orders["ftf"] / (2 * math.pi), Z / (math.pi * (D + dc))
            self.offset = -Z * fault.position_rad / (2 * math.pi)
        elif fault.kind == "inner_race":
            self.rate, self.per_m = Z * (1 - self.orders["ftf"]) / (2 * math.pi), Z / (math.pi * (D - dc))
            self.offset = Z * fault.position_rad / (2 * math.pi)
        else:  # two strikes per spin revolution
            self.rate, self.per_m = self.orders["bsf"] / math.pi, 2.0 / (math.pi * d)
            self.offset = 0.0
        self.next = 0  # first passage not yet wholly before the current block

    def width(self, shaft_angle: float) -> float:
        return self.fault.width_after((shaft_angle - self.angle0) / (2 * math.pi))

    def element_angle(self, shaft_angle: np.ndarray) -> np.ndarray:
        """Angle from the load direction of the element over (or carrying) the defect [rad]."""
        kind, p = self.fault.kind, self.fault.position_rad
        if kind == "outer_race":
            return np.full_like(shaft_angle, p)
        if kind == "inner_race":
            return p + shaft_angle
        return p + self.orders["ftf"] * shaft_angle

    def lost(self, shaft_angle: np.ndarray) -> np.ndarray:
        """Geometry lost h [m] at every sample of a block (the shaft angles of its samples)."""
        count = self.rate * shaft_angle + self.offset  # kinematic passage count
        width = self.width(float(shaft_angle[0]))
        w_count = width * self.per_m
        h = np.zeros_like(shaft_angle)
        if w_count <= 0:  # a growing defect not yet begun
            return h
        # the passages that may touch the block: slip moves a start by far less than a passage
        last = max(self.next, math.ceil(count[-1] - self.passages.drift(self.next)) + 2)
        k = np.arange(self.next, last + 1)
        starts = self.passages.start(k)
        _passes(np.ascontiguousarray(count), starts, w_count, width, self.fault.depth_m, self.radius, h)
        done = np.flatnonzero(starts + w_count < count[-1])
        if done.size:  # passages wholly before the next block
            self.next = int(k[done[-1]]) + 1
        return h


class BearingDefects:
    """The force the configured bearing defects put on the shafts, block by block.

    ``loads`` are the reference radial loads [N] of the bearings (at the configuration's operating
    point), ``stiffness`` their configured radial stiffnesses [N/m]; ``faults`` the defects in force.
    """

    def __init__(
        self,
        bearings: dict[str, BearingSpec],
        stiffness: dict[str, float],
        reference_loads: dict[str, float],
        faults: tuple[BearingFault, ...],
        seed: int = 0,
    ) -> None:
        self.bearings = bearings
        self.zones = {
            name: LoadZone(b, stiffness[name], reference_loads[name]) for name, b in bearings.items()
        }
        self.seed = int(seed)
        self._count = 0
        self._defects: list[_Defect] = []
        self.set_faults(faults, {})

    def set_faults(self, faults: tuple[BearingFault, ...], shaft_angles: dict[str, float]) -> None:
        """The defects in force from now on (growth counts from the shaft angles given)."""
        self.faults = tuple(faults)
        defects = []
        for f in self.faults:
            defects.append(_Defect(f, self.bearings[f.bearing], self.seed, self._count,
                                   shaft_angles.get(f.bearing, 0.0)))  # fmt: skip
            self._count += 1
        self._defects = defects

    def widths(self, shaft_angles: dict[str, float]) -> list[float]:
        """Each fault's width now [m] (it may have grown)."""
        return [d.width(shaft_angles[d.fault.bearing]) for d in self._defects]

    def forces(self, shaft_angle: dict[str, np.ndarray], load: float) -> np.ndarray:
        """(4, n): force of the defects on the shafts [N]: pinion fx, fy, gear fx, fy (model frame).

        ``shaft_angle``: each shaft's total rotation angle over the block's samples [rad];
        ``load``: the static radial load of each bearing [N] (the static mesh load)."""
        n = len(next(iter(shaft_angle.values())))
        out = np.zeros((4, n))
        for d in self._defects:
            name = d.fault.bearing
            theta = shaft_angle[name]
            h = d.lost(theta)
            hit = h > 0
            if not hit.any():
                continue
            zone = self.zones[name]
            phi = d.element_angle(theta[hit])
            delta = zone.compression(phi, load)
            q0 = zone.K_n * np.clip(delta, 0.0, None) ** 1.5
            q1 = zone.K_n * np.clip(delta - h[hit], 0.0, None) ** 1.5
            # the load direction: the mesh pushes the pinion towards -x, the gear towards +x; the
            # element angle turns with the shaft (pinion about +z, gear about -z)
            base, sense, row = (math.pi, 1.0, 0) if name == "pinion" else (0.0, -1.0, 2)
            ang = base + sense * phi
            out[row, hit] = (q0 - q1) * np.cos(ang)
            out[row + 1, hit] = (q0 - q1) * np.sin(ang)
        return out
