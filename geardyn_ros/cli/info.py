"""``geardyn info``: geometry, timing, mesh stiffness and natural frequencies of a gear pair."""

from __future__ import annotations

import math

import numpy as np

from ..core import eq21_frequencies, ste_harmonics
from ..core.bearings import BearingKinematics
from ..core.units import rpm_from_rad_per_s
from .base import Command, add_op, add_source, op_from, system_from


def arguments(p) -> None:
    add_source(p)
    add_op(p)


def run(args) -> dict:
    system = system_from(args)
    op = op_from(args, system, friction_law="none")
    geo, b = system.geometry, system.bodies
    model = system.model(op)
    table = model.table
    k_m = table.mean_stiffness
    f3 = eq21_frequencies(k_m=k_m, m_e=system.J_e, m_p=b.m_p, m_g=b.m_g, K_px=b.K_px, K_gx=b.K_gx)
    out = {
        "name": system.config.name,
        "speed_rpm": rpm_from_rad_per_s(op.speed),
        "torque_n_m": op.torque,
        "contact_ratio": geo.contact_ratio,
        "base_pitch_m": geo.base_pitch,
        "mesh_period_s": model.mesh_period,
        "mesh_frequency_hz": 1.0 / model.mesh_period,
        **{k: v for k, v in geo.timing(op.speed).items() if k != "t_c"},
        "mean_mesh_stiffness_n_per_m": k_m,
        "natural_frequencies_hz": [float(f) for f in model.natural_frequencies()],
        "rigid_body_modes": 1,
        "natural_frequencies_3dof_hz": [float(f) for f in f3],
        "sdof_natural_frequency_hz": math.sqrt(k_m / system.J_e) / (2 * math.pi),
        "ste_harmonics_m": [float(a) for a in ste_harmonics(table)],
        "ste_mean_m": float(np.mean(table.uniform(1024)[1])),
        "geometry": geo.summary(),
        "bodies": {k: getattr(b, k) for k in ("m_p", "m_g", "J_p", "J_g", "K_px", "K_py", "K_gx", "K_gy")},
        "bearings": _bearings(system, op.speed),
        "derived": list(b.derived),
        "notes": list(system.config.notes),
    }
    out["t_b_s"], out["t_p_s"] = out.pop("t_b"), out.pop("t_p")
    return out


def _bearings(system, pinion_speed: float) -> dict:
    """Each configured rolling-element bearing: its geometry and characteristic frequencies [Hz] at
    its shaft's speed."""
    out = {}
    ratio = system.geometry.z_p / system.geometry.z_g
    for name, speed in (("pinion", pinion_speed), ("gear", pinion_speed * ratio)):
        bearing = getattr(system.config.bearings, name)
        if bearing is not None:
            freq = BearingKinematics(bearing).frequencies(speed)
            out[name] = {"preset": bearing.preset, "source": bearing.source, "elements": bearing.elements,
                         **{f"{k}_hz": v for k, v in freq.items()}}  # fmt: skip
    return out


def human(res: dict) -> None:
    print(f"{res['name']}: contact ratio {res['contact_ratio']:.4f}, "
          f"base pitch {res['base_pitch_m'] * 1e3:.4f} mm")  # fmt: skip
    print(f"  at {res['speed_rpm']:.1f} rpm, {res['torque_n_m']:.3f} N m: mesh frequency "
          f"{res['mesh_frequency_hz']:.2f} Hz (t_c {res['mesh_period_s'] * 1e3:.4f} ms)")  # fmt: skip
    print(f"  mean mesh stiffness {res['mean_mesh_stiffness_n_per_m']:.4e} N/m")
    print("  natural frequencies (6-DOF, averaged, Hz): "
          + ", ".join(f"{f:.0f}" for f in res["natural_frequencies_hz"]))  # fmt: skip
    print("  Eq. 21 3-DOF (Hz): " + ", ".join(f"{f:.0f}" for f in res["natural_frequencies_3dof_hz"])
          + f"; SDOF {res['sdof_natural_frequency_hz']:.0f} Hz")  # fmt: skip
    print("  STE mesh harmonics 1-5 (um): " + ", ".join(f"{a * 1e6:.4f}" for a in res["ste_harmonics_m"]))
    for name, b in res["bearings"].items():
        print(f"  {name} bearing ({b['preset'] or str(b['elements']) + ' elements'}): FTF {b['ftf_hz']:.2f}, "
              f"BPFO {b['bpfo_hz']:.2f}, BPFI {b['bpfi_hz']:.2f}, BSF {b['bsf_hz']:.2f} Hz")  # fmt: skip
    for d in res["derived"]:
        print(f"  note: {d}")


COMMAND = Command("info", "geometry, timing, stiffness and natural frequencies", arguments, run, human)
