"""``geardyn friction``: the Benedict-Kelley friction coefficient along the path of contact."""

from __future__ import annotations

import numpy as np

from ..core.units import rpm_from_rad_per_s
from .base import Command, add_op, add_source, op_from, system_from


def arguments(p) -> None:
    add_source(p)
    add_op(p)


def run(args) -> dict:
    system = system_from(args)
    op = op_from(args, system)
    u, mu, xg = system.friction.benedict_kelley(torque=op.torque, speed=op.speed, oil_temp_c=op.oil_temp_c)
    geo = system.geometry
    roll = geo.pinion_roll_angle(u)
    return {
        "name": system.config.name,
        "law": "benedict_kelley",
        "speed_rpm": rpm_from_rad_per_s(op.speed),
        "torque_n_m": op.torque,
        "oil_temp_c": op.oil_temp_c,
        "dynamic_viscosity_pa_s": system.friction.viscosity.dynamic(op.oil_temp_c),
        "mu_mean": system.friction.loaded_mean(mu, xg),
        "mu_cap": system.config.friction.mu_local_max,
        "pitch_roll_angle_rad": geo.L_XP / geo.r_bp,
        "roll_angle_rad": roll[::8].tolist(),
        "mu": np.minimum(mu, system.config.friction.mu_local_max)[::8].tolist(),
        "load_share": xg[::8].tolist(),
    }


def human(res: dict) -> None:
    print(f"{res['name']}: Benedict-Kelley mean mu = {res['mu_mean']:.4f} at {res['speed_rpm']:.0f} rpm, "
          f"{res['torque_n_m']:.2f} N m, {res['oil_temp_c']:.1f} degC "
          f"(oil {res['dynamic_viscosity_pa_s'] * 1e3:.2f} mPa s)")  # fmt: skip


COMMAND = Command("friction", "Benedict-Kelley friction along the path of contact", arguments, run, human)
