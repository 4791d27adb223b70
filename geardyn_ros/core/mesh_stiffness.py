"""Realistic time-varying mesh stiffness (paper Eqs. 2-3) from a static loaded contact analysis.

Over one mesh cycle, for a given input torque, the pairs in contact share the load by
deflection compatibility: each pair i closes its initial separation e_i (the tip relief of
both flanks at its contact point) and deflects by N_i / k_pair(u_i), and all pairs in
contact share one static transmission error delta_s along the line of action:

    N_i = max(0, (delta_s - e_i) k_pair(u_i)),    sum N_i = W = T_p / r_bp.

From it, exactly as Eq. 2 defines it, the effective, load-dependent pair stiffness
k_i = N_i / delta_s (delta_s = r_bp theta_p with the gear held), so sum k_i = W / delta_s.

Under load the teeth also touch outside the theoretical path of contact: the tip corner of
the driving (driven) tooth meets the mating involute flank before A (after D) once the
deflection of the loaded pairs exceeds their geometric gap, which grows quadratically from
zero at A and D (``tip_corner_gap``, exact involute geometry). That premature and
prolonged contact is part of the analysis (with the pair stiffness of the nearest end of
the path), so k_i(t) rises and falls continuously as the paper's finite-element k(t) does,
instead of jumping where a pair enters or leaves. A user's table is used as given.

The result is stored per mesh cycle as two segments, [0, s_exit] and [s_exit, lambda],
where s_exit is the roll distance at which the oldest pair leaves contact: all jumps of
k_i(s) happen at segment ends (entry at s = 0, exit at s_exit), so linear interpolation
inside a segment is exact at the nodes and never smears a jump.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from .config import ConfigError, GearboxConfig, GearSpec, ToothFault, resolve_table_path
from .geometry import GearPairGeometry
from .tooth_stiffness import ToothCompliance, hertz_stiffness, pair_stiffness_along_path

__all__ = [
    "CycleTable",
    "MeshStiffnessModel",
    "StiffnessTableError",
    "read_stiffness_table",
    "tip_corner_gap",
]

_EXTENSION_MAX = 0.3  # furthest premature/prolonged contact considered [base pitches]
_GAP_CAP_MODULES = 0.02  # ... and the corner gap there at most [modules] (64 um at m = 3.175 mm)


class StiffnessTableError(ConfigError):
    """A user's k(tau) table cannot be used."""


@dataclass(frozen=True)
class CycleTable:
    """Static contact analysis over one mesh cycle at one torque.

    ``s`` is the roll distance in the cycle [m] at the nodes of the two segments
    (``segment`` says which, 0 or 1); at the shared node s_exit both one-sided limits are
    stored. ``k`` (nodes, n+1) pair stiffness [N/m], ``load`` (nodes, n+1) pair loads [N],
    ``ste`` static transmission error [m], ``u`` (nodes, n+1) position of each pair on
    its path from A [m], ``in_contact`` boolean.
    """

    s: np.ndarray
    segment: np.ndarray
    k: np.ndarray
    load: np.ndarray
    ste: np.ndarray
    u: np.ndarray
    in_contact: np.ndarray
    s_exit: float
    base_pitch: float
    torque: float
    total_load: float
    offsets: np.ndarray  # (n_slots,) roll distance from A of each pair slot at s = 0 [m]

    @cached_property
    def _segments(self) -> tuple[np.ndarray, np.ndarray]:
        return self.segment == 0, self.segment == 1

    @cached_property
    def segment_stiffness(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(s, k) of each segment, k as (slots, nodes), contiguous: what compiled code interpolates."""
        out = []
        for sel in self._segments:
            out += [np.ascontiguousarray(self.s[sel]), np.ascontiguousarray(self.k[sel].T)]
        return tuple(out)

    @cached_property
    def segment_ste(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(s, ste) of each segment, contiguous: what compiled code interpolates (``static_te``)."""
        out = []
        for sel in self._segments:
            out += [np.ascontiguousarray(self.s[sel]), np.ascontiguousarray(self.ste[sel])]
        return tuple(out)

    def _interp(self, s, values: np.ndarray) -> np.ndarray:
        s = np.asarray(s, dtype=float)
        if s.ndim == 0:  # one point (reference integrators): one segment, no masks
            sel = self._segments[int(s >= self.s_exit)]
            xs, vs = self.s[sel], values[sel]
            if vs.ndim == 1:
                return np.interp(s, xs, vs)
            return np.array([np.interp(s, xs, vs[:, i]) for i in range(vs.shape[1])])
        seg = s >= self.s_exit
        out = np.empty(s.shape + values.shape[1:])
        for j, sel in enumerate(self._segments):
            mask = seg == j
            xs = self.s[sel]
            if values.ndim == 1:
                out[mask] = np.interp(s[mask], xs, values[sel])
            else:
                for i in range(values.shape[1]):
                    out[mask, i] = np.interp(s[mask], xs, values[sel, i])
        return out

    def pair_stiffness(self, s) -> np.ndarray:
        """k_i(s) [N/m], shape s.shape + (n+1,), for roll distance s in [0, lambda)."""
        return self._interp(s, self.k)

    def pair_load(self, s) -> np.ndarray:
        return self._interp(s, self.load)

    def static_te(self, s) -> np.ndarray:
        return self._interp(s, self.ste)

    def along_path(self, u, values: np.ndarray) -> np.ndarray:
        """A per-pair quantity (``self.k``, ``self.load``) of one pair at roll distance u from A."""
        u = np.asarray(u, dtype=float)
        lam = self.base_pitch
        slot = np.clip(np.searchsorted(-self.offsets, -u, side="left"), 0, self.offsets.size - 1)
        # the slot whose cycle window [offset, offset + lambda) holds u
        slot = np.where(u < self.offsets[slot], np.minimum(slot + 1, self.offsets.size - 1), slot)
        s = np.clip(u - self.offsets[slot], 0.0, lam * (1 - 1e-15))
        return self._interp(s, values)[np.arange(u.size), slot]

    @cached_property
    def mean_stiffness(self) -> float:
        """Time-average over the cycle of sum_i k_i [N/m]."""
        total = self.k.sum(axis=1)
        acc = 0.0
        for j in (0, 1):
            sel = self.segment == j
            acc += np.trapezoid(total[sel], self.s[sel])
        return float(acc / self.base_pitch)

    def uniform(self, points: int) -> tuple[np.ndarray, np.ndarray]:
        """(s, STE) on a uniform grid of the cycle (for spectra)."""
        s = np.arange(points) * self.base_pitch / points
        return s, self.static_te(s)


@dataclass
class MeshStiffnessModel:
    """k(tau) of the configured pair: the potential-energy analysis or a user's table."""

    geometry: GearPairGeometry
    config: GearboxConfig
    points_per_cycle: int = 256
    user_table: tuple[np.ndarray, np.ndarray] | None = None
    _tables: dict[tuple, CycleTable] = field(default_factory=dict, repr=False)
    _unloaded: dict[tuple, tuple] = field(default_factory=dict, repr=False)
    _cracked: dict[tuple, ToothCompliance] = field(default_factory=dict, repr=False)

    @classmethod
    def from_config(cls, cfg: GearboxConfig, geometry: GearPairGeometry | None = None) -> MeshStiffnessModel:
        geo = geometry or GearPairGeometry.from_config(cfg)
        table = None
        if cfg.mesh_stiffness.source == "table":
            table = read_stiffness_table(resolve_table_path(cfg), geo)
        return cls(geometry=geo, config=cfg, user_table=table,
                   points_per_cycle=cfg.mesh_stiffness.points_per_mesh_cycle)  # fmt: skip

    # ---- the single pair along its path ----------------------------------------------
    @cached_property
    def _teeth(self) -> tuple[ToothCompliance, ToothCompliance, float]:
        g, c = self.geometry, self.config
        kw = dict(module=g.module, pressure_angle=g.pressure_angle, face_width=g.face_width)
        return (ToothCompliance.build(c.pinion, **kw), ToothCompliance.build(c.gear, **kw),
                hertz_stiffness(c.pinion, c.gear, g.face_width))  # fmt: skip

    @property
    def contact_end(self) -> float:
        """Roll distance from A at which a pair leaves contact (sigma lambda, or the table's end)."""
        if self.user_table is not None:
            return float(self.user_table[0][-1])
        return self.geometry.contact_length

    def unloaded_pair_stiffness(self, u, fault: ToothFault | None = None) -> np.ndarray:
        """Stiffness [N/m] of one pair at roll distance u from A, ignoring separations
        (beyond the path of contact: that of its nearest end); with ``fault``, of a pair one of
        whose teeth has that fault."""
        u = np.asarray(u, dtype=float)
        if self.user_table is not None:
            xs, ks = self.user_table
            k = np.interp(u, xs, ks, left=0.0, right=0.0)
            return k if fault is None or fault.kind == "profile_error" else k * self._width_left(u, fault)
        tp, tg, kh = self._teeth
        on_path = np.clip(u, 0.0, self.contact_end)
        if fault is None:
            return pair_stiffness_along_path(self.geometry, tp, tg, kh, on_path)
        if fault.kind == "missing":
            return np.zeros_like(u)
        if fault.kind == "profile_error":  # a separation (see _analyse), not a stiffness change
            return pair_stiffness_along_path(self.geometry, tp, tg, kh, on_path)
        if fault.kind == "root_crack":
            cracked = self._cracked_tooth(fault.gear, fault.crack_depth_m, fault.crack_angle_rad)
            tp, tg = (cracked, tg) if fault.gear == "pinion" else (tp, cracked)
            return pair_stiffness_along_path(self.geometry, tp, tg, kh, on_path)
        left = self._width_left(u, fault)
        if fault.kind == "spall":  # the contact (Hertz) width is lost, the tooth body is whole
            with np.errstate(divide="ignore"):
                k_h = np.where(left > 0, kh * left, 0.0)
                return np.where(left > 0, pair_stiffness_along_path(self.geometry, tp, tg, k_h, on_path), 0.0)
        # chipped: the pair carries on the remaining width as a narrower pair
        return pair_stiffness_along_path(self.geometry, tp, tg, kh, on_path) * left

    def profile_position(self, u, gear: str) -> np.ndarray:
        """Position on the active profile of the ``gear``'s tooth (0: its start, 1: its tip)
        of the contact at roll distance u from A (outside 0 ... 1 beyond the path)."""
        p = np.asarray(u, dtype=float) / self.contact_end
        return p if gear == "pinion" else 1.0 - p

    def _width_left(self, u, fault: ToothFault) -> np.ndarray:
        """Fraction of the face width still in contact at u on a spalled or chipped tooth."""
        p = self.profile_position(u, fault.gear)
        b = self.geometry.face_width
        lost = min(fault.width_m / b, 1.0)
        if fault.kind == "spall":
            centre = fault.profile_position
            if centre is None:
                centre = float(self.profile_position(self.geometry.L_AP, fault.gear))
            inside = np.abs(p - centre) * self.contact_end <= fault.length_m / 2
        elif fault.kind == "chipped":
            inside = (1.0 - p) * self.contact_end <= fault.depth_m
        else:
            return np.zeros_like(p) if fault.kind == "missing" else np.ones_like(p)
        return np.where(inside, 1.0 - lost, 1.0)

    def _cracked_tooth(self, gear: str, depth: float, angle: float) -> ToothCompliance:
        key = (gear, depth, angle)
        tooth = self._cracked.get(key)
        if tooth is None:
            g = self.geometry
            try:
                tooth = ToothCompliance.build(getattr(self.config, gear), module=g.module,
                                              pressure_angle=g.pressure_angle, face_width=g.face_width,
                                              crack=(depth, angle))  # fmt: skip
            except ValueError as err:
                raise ConfigError(f"tooth fault on the {gear}: {err}") from None
            self._cracked[key] = tooth
        return tooth

    @cached_property
    def _corner_gaps(self) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
        """(d, gap) tables beyond D (pinion tip corner) and before A (gear tip corner)."""
        g = self.geometry
        d = np.linspace(0.0, _EXTENSION_MAX * g.base_pitch, 241)
        beyond_d = tip_corner_gap(g.r_bp, g.L_XD, g.r_bg, g.L_XY, d)
        before_a = tip_corner_gap(g.r_bg, g.L_XY - g.L_XA, g.r_bp, g.L_XY, d)
        return (d, beyond_d), (d, before_a)

    @cached_property
    def support(self) -> tuple[float, float]:
        """Roll distances from A between which a pair can touch under load [m]."""
        if self.user_table is not None or not self.config.mesh_stiffness.tip_corner_contact:
            return 0.0, self.contact_end
        (d, gd), (_, ga) = self._corner_gaps
        cap = _GAP_CAP_MODULES * self.geometry.module
        return -float(np.interp(cap, ga, d)), self.contact_end + float(np.interp(cap, gd, d))

    @cached_property
    def slot_offsets(self) -> np.ndarray:
        """Roll distance from A [m] of each pair slot at the start of a mesh cycle, oldest
        first (whole base pitches; slot i = n - m is the paper's pair i). Torque-independent."""
        lam = self.geometry.base_pitch
        u_lo, u_hi = self.support
        return np.arange(math.floor(u_hi / lam), math.floor(u_lo / lam) - 1, -1) * lam

    def separation(self, u) -> np.ndarray:
        """Initial separation e(u) [m] of a pair at u: tip relief of both flanks, and beyond
        the path of contact the gap between the tip corner and the mating flank."""
        g = self.geometry
        u = np.asarray(u, dtype=float)
        if self.user_table is not None:  # a measured/FE k(tau) already includes all of this
            return np.zeros_like(u)
        end = self.contact_end
        on_path = np.clip(u, 0.0, end)
        e = np.zeros_like(u)
        errors = self.config.gear_errors
        for gear, spec, roll, r_b, r_o in (
            ("pinion", self.config.pinion, g.pinion_roll_angle(on_path), g.r_bp, g.r_op),
            ("gear", self.config.gear, g.gear_roll_angle(on_path), g.r_bg, g.r_og),
        ):
            e = e + _relief(spec, roll, r_b, r_o)
            slope = getattr(errors, f"{gear}_profile_slope_error_m")
            if slope:
                e = e + slope * self.profile_position(on_path, gear)
        (d, gd), (_, ga) = self._corner_gaps
        e = e + np.where(u > end, np.interp(u - end, d, gd, right=np.inf), 0.0)
        return e + np.where(u < 0.0, np.interp(-u, d, ga, right=np.inf), 0.0)

    # ---- the loaded analysis over one cycle --------------------------------------------
    def cycle_table(self, torque: float, slot_faults: tuple[tuple[int, ToothFault], ...] = ()) -> CycleTable:
        """Static loaded contact analysis at pinion torque ``torque`` [N*m] (cached); with
        ``slot_faults`` ((slot, fault), ...), of a cycle in which those pair slots hold a
        faulty tooth (the load shares out again among the pairs in contact)."""
        key = _table_key(torque, slot_faults)
        table = self._tables.get(key)
        if table is None:
            table = self._remember(key, self._analyse(float(torque), slot_faults))
        return table

    def seed(self, table: CycleTable, slot_faults: tuple[tuple[int, ToothFault], ...] = ()) -> None:
        """Take a table computed elsewhere (another process) as ``cycle_table(table.torque, slot_faults)``."""
        self._remember(_table_key(table.torque, slot_faults), table)

    def _remember(self, key: tuple, table: CycleTable) -> CycleTable:
        if len(self._tables) > 256:
            self._tables.clear()
        self._tables[key] = table
        return table

    def _unloaded_cycle(self, slot_faults: tuple[tuple[int, ToothFault], ...]) -> tuple:
        """What the loaded analysis of a cycle starts from and the load does not change (cached by
        ``slot_faults``): the grid s, its segments, each slot's u, whether it is on the path, its
        unloaded stiffness and its separation (the tooth compliances along the path: the costly
        part of an analysis, ~1 ms with a faulty tooth, is then done once per fault set)."""
        out = self._unloaded.get(slot_faults)
        if out is not None:
            return out
        g = self.geometry
        lam, n = g.base_pitch, g.n
        u_end = self.contact_end
        s_exit = u_end - n * lam
        if not 0.0 < s_exit <= lam:  # integer contact ratio or a short table
            s_exit = min(max(s_exit, 1e-9 * lam), lam)
        M = self.points_per_cycle
        grid = np.arange(M + 1) * lam / M
        seg0 = np.concatenate([grid[grid < s_exit], [s_exit]])
        seg1 = np.concatenate([[s_exit], grid[grid > s_exit]])
        if seg1[-1] < lam:
            seg1 = np.append(seg1, lam)
        s = np.concatenate([seg0, seg1])
        segment = np.concatenate([np.zeros(seg0.size, int), np.ones(seg1.size, int)])
        offsets = self.slot_offsets
        u_lo, u_hi = self.support
        if slot_faults and self.user_table is None and self.config.mesh_stiffness.tip_corner_contact:
            # a weak or missing tooth can leave a gap that only the neighbours' tip corners close:
            # allow their contact as far as the corner-gap tables reach (a gap > the cap never
            # closes in a healthy cycle, so the healthy pairs see the same analysis)
            d_max = _EXTENSION_MAX * lam
            u_lo, u_hi = -d_max, u_end + d_max
        u = s[:, None] + offsets[None, :]
        # In segment 0 the oldest pair is still in contact up to and including s_exit; in
        # segment 1 it has left (its u is past the end); s = lambda is the left limit
        # before the next pair enters at A.
        in_path = (u >= u_lo) & np.where(segment[:, None] == 0, u <= u_hi * (1 + 1e-12), u < u_hi)
        k_pair = self.unloaded_pair_stiffness(u)
        healthy = k_pair.copy()
        for slot, fault in slot_faults:  # two faults in one pair: their stiffness ratios multiply
            with np.errstate(invalid="ignore", divide="ignore"):
                ratio = self.unloaded_pair_stiffness(u[:, slot], fault) / healthy[:, slot]
            k_pair[:, slot] *= np.nan_to_num(ratio, nan=0.0)
        k_pair = np.where(in_path, k_pair, 0.0)
        e = np.where(in_path, self.separation(u), np.inf)
        for slot, fault in slot_faults:
            if fault.kind == "profile_error":
                e[:, slot] += fault.deviation_m
        if len(self._unloaded) > 64:
            self._unloaded.clear()
        out = (s, segment, u, in_path, k_pair, e, s_exit)
        for a in out[:-1]:
            a.setflags(write=False)  # shared by the tables of every load
        self._unloaded[slot_faults] = out
        return out

    def _analyse(self, torque: float, slot_faults: tuple[tuple[int, ToothFault], ...] = ()) -> CycleTable:
        g = self.geometry
        lam = g.base_pitch
        s, segment, u, in_path, k_pair, e, s_exit = self._unloaded_cycle(slot_faults)
        W = max(torque, 1e-9) / g.r_bp
        try:
            delta = _compatible_deflection(W, np.where(in_path & (k_pair > 0), k_pair, 0.0), e)
        except StiffnessTableError:
            if not slot_faults:
                raise
            raise StiffnessTableError(
                f"tooth faults {[(f.kind, f.gear, f.tooth) for _, f in slot_faults]}: part of the mesh cycle "
                "has no tooth pair that can carry load (the gears would separate, which this linear model "
                "cannot follow)"
            ) from None
        active = in_path & (k_pair > 0) & (delta[:, None] > e)
        load = np.where(active, (delta[:, None] - np.where(active, e, 0.0)) * k_pair, 0.0)
        k_eff = load / delta[:, None]
        return CycleTable(s=s, segment=segment, k=k_eff, load=load, ste=delta, u=u,
                          in_contact=active, s_exit=s_exit, base_pitch=lam, torque=torque,
                          total_load=W, offsets=self.slot_offsets)  # fmt: skip

    def single_pair_curve(self, torque: float, points: int = 400) -> tuple[np.ndarray, np.ndarray]:
        """k(tau) of one pair followed through its mesh (Eq. 3): (u from A [m], k [N/m])."""
        table = self.cycle_table(torque)
        u_lo, u_hi = self.support
        u = np.linspace(u_lo, u_hi, points)
        return u, table.along_path(u, table.k)


def tip_corner_gap(r_b1: float, rho_tip: float, r_b2: float, L: float, d) -> np.ndarray:
    """Gap [m, along the LOA] between the tip corner of body 1 and the involute flank of body 2.

    Body 1 (base radius r_b1, tip roll length rho_tip) has rolled d [m] past the point
    where its tip leaves the line of action; body 2 (base radius r_b2) has its base-circle
    tangent point L [m] from body 1's along the LOA. The gap is the rotation of body 2
    times r_b2 that would bring its flank onto the corner (zero at d = 0, ~ d^2 after).
    """
    d = np.asarray(d, dtype=float)
    beta = d / r_b1  # body 1 turned past the end of contact
    qx = r_b1 * np.sin(beta) + rho_tip * np.cos(beta)
    qy = r_b1 * np.cos(beta) - rho_tip * np.sin(beta)
    cx, cy = L, r_b1 + r_b2  # centre of body 2 in body 1's LOA frame
    rx, ry = qx - cx, qy - cy
    rho_r = np.sqrt(np.maximum(rx**2 + ry**2 - r_b2**2, 0.0))  # flank roll length at the corner radius
    gam = (rho_r - (L - rho_tip - d)) / r_b2
    fx = r_b2 * np.sin(gam) - rho_r * np.cos(gam)
    fy = -r_b2 * np.cos(gam) - rho_r * np.sin(gam)
    ang = np.arctan2(ry, rx) - np.arctan2(fy, fx)
    return np.abs(r_b2 * ((ang + np.pi) % (2 * np.pi) - np.pi))


def _table_key(torque: float, slot_faults: tuple) -> tuple:
    return (round(float(torque), 9), slot_faults)


def _compatible_deflection(W: float, k: np.ndarray, e: np.ndarray) -> np.ndarray:
    """The delta of each row that solves sum_i k_i max(0, delta - e_i) = W (k_i >= 0).

    The left side is piecewise linear and increasing in delta: with the separations sorted,
    delta_j = (W + sum_{i<=j} k_i e_i) / sum_{i<=j} k_i holds for the largest j whose own
    separation it exceeds.
    """
    e = np.where(k > 0, e, np.inf)
    order = np.argsort(e, axis=1)
    es = np.take_along_axis(e, order, axis=1)
    ks = np.take_along_axis(k, order, axis=1)
    ksum = np.cumsum(ks, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        cand = (W + np.cumsum(np.where(ks > 0, ks * es, 0.0), axis=1)) / ksum
    ok = (ksum > 0) & (cand > es)
    if not np.all(ok.any(axis=1)):
        raise StiffnessTableError("no tooth pair carries load somewhere in the mesh cycle")
    last = ok.shape[1] - 1 - np.argmax(ok[:, ::-1], axis=1)
    return cand[np.arange(cand.shape[0]), last]


def _relief(spec: GearSpec, roll, r_b: float, r_o: float) -> np.ndarray:
    rel = spec.tip_relief
    roll = np.asarray(roll, dtype=float)
    if rel is None or rel.amount_m == 0.0:
        return np.zeros_like(roll)
    g_tip = math.sqrt(r_o**2 - r_b**2) / r_b
    x = np.clip((roll - rel.start_roll_angle_rad) / (g_tip - rel.start_roll_angle_rad), 0.0, None)
    return rel.amount_m * (x if rel.shape == "linear" else x**2)


def read_stiffness_table(path: Path, geo: GearPairGeometry) -> tuple[np.ndarray, np.ndarray]:
    """Read a k(tau) CSV: (roll distance from A [m], pair stiffness [N/m]), validated."""
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            rows = [r for r in csv.reader(fh) if r and not r[0].lstrip().startswith("#")]
    except OSError as err:
        raise StiffnessTableError(f"mesh_stiffness.table_path: cannot read {path}: {err.strerror}") from None
    if len(rows) < 3:
        raise StiffnessTableError(f"{path}: needs a header line and at least two rows of data")
    header = [h.strip() for h in rows[0]]
    allowed = {"roll_distance_m", "cycle_fraction"}
    if len(header) != 2 or header[0] not in allowed or header[1] != "stiffness_n_per_m":
        raise StiffnessTableError(
            f"{path}: header {header!r} must be 'roll_distance_m,stiffness_n_per_m' or "
            f"'cycle_fraction,stiffness_n_per_m'"
        )
    try:
        data = np.array([[float(a), float(b)] for a, b in (r[:2] for r in rows[1:])])
    except ValueError as err:
        raise StiffnessTableError(f"{path}: {err}") from None
    x, k = data[:, 0], data[:, 1]
    line = next((i + 2 for i, v in enumerate(data) if not np.all(np.isfinite(v))), None)
    if line is not None:
        raise StiffnessTableError(f"{path}: line {line} holds a value that is not finite")
    if header[0] == "cycle_fraction":
        x = x * geo.base_pitch
    span = (geo.n + 1) * geo.base_pitch
    if x[0] < 0 or np.any(np.diff(x) <= 0):
        raise StiffnessTableError(f"{path}: the abscissa must start at >= 0 and increase strictly")
    if x[-1] > span * (1 + 1e-9):
        raise StiffnessTableError(
            f"{path}: the table spans {x[-1]:.6g} m of roll, more than the {geo.n + 1} mesh cycles "
            f"({span:.6g} m) a pair can be in contact"
        )
    if x[-1] <= geo.n * geo.base_pitch:
        raise StiffnessTableError(
            f"{path}: the table ends at {x[-1]:.6g} m, so fewer than {geo.n + 1} pairs overlap; "
            f"a contact ratio of {geo.contact_ratio:.3f} needs it to reach past "
            f"{geo.n * geo.base_pitch:.6g} m"
        )
    bad = np.flatnonzero((k < 0) | (k > 1e12))
    if bad.size:
        raise StiffnessTableError(
            f"{path}: stiffness_n_per_m = {k[bad[0]]!r} on line {bad[0] + 2} is outside 0 to 1e12 N/m"
        )
    return x - x[0], k
