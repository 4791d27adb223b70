"""Where Rerun data goes, and the decimation policies: parsed without importing rerun (the
node checks its parameters at start-up, before it decides to load the viewer SDK)."""

from __future__ import annotations

__all__ = ["DECIMATIONS", "TARGETS", "parse_target"]

DECIMATIONS = ("minmax", "stride", "none")
TARGETS = "spawn, connect[:URL], serve[:HOST:PORT] or FILE.rrd"
DEFAULT_URL = "rerun+http://127.0.0.1:9876/proxy"
DEFAULT_SERVE = ("127.0.0.1", 9090)


def parse_target(target: str) -> tuple[str, object]:
    """``("rrd", path)``, ``("spawn", None)``, ``("connect", url)`` or ``("serve", (host, port))``;
    ValueError naming the target and what is allowed otherwise."""
    if target.endswith(".rrd"):
        return "rrd", target
    if target == "spawn":
        return "spawn", None
    if target == "connect" or target.startswith(("connect:", "rerun+http")):
        if target.startswith("rerun+http"):
            return "connect", target
        return "connect", target.partition(":")[2] or DEFAULT_URL
    if target == "serve":
        return "serve", DEFAULT_SERVE
    if target.startswith("serve:"):
        host, _, port = target.split(":", 1)[1].rpartition(":")
        if not port.isdigit():
            raise ValueError(f"rerun target {target!r}: expected serve:HOST:PORT, e.g. serve:127.0.0.1:9090")
        return "serve", (host or DEFAULT_SERVE[0], int(port))
    raise ValueError(f"rerun target {target!r} is not allowed; allowed: {TARGETS}")
