"""The Rerun sink: time series, spectra, the gear pair and the state, with a ready layout.

Entities (all under the recording root):

* ``signals/<group>`` - time series (``Scalars``, several named series per entity), logged in
  columns with ``send_columns`` every ``flush_period`` of stream time, after decimation:
  ``minmax`` (default) keeps, for every bucket of N = round(sample_rate / rate) samples, each
  channel's minimum and maximum, in the order they occur, at the bucket's first and middle
  instants (values exact, times within a bucket; peaks are never lost); ``stride`` keeps every
  N-th sample at its own time; ``none`` keeps every sample.
* ``spectra/<channel>`` - amplitude spectra (Hann window, ``spectrum_window`` of samples) drawn as
  traces every ``spectrum_period``, level in dB below each trace's peak (60 dB range), with the
  mesh harmonics (``spectra/mesh_harmonics``) and the model's natural frequencies
  (``spectra/natural_frequencies``) marked. x is frequency in kHz.
* ``gears/...`` - the pair in its plane [mm]: both gears' involute teeth meshing at the current
  mesh phase, the line of action, the points X A B P C D Y, the contact points of the pairs in
  force, and arrows for their normal and friction forces, ``gear_rate`` times per second.
* ``state`` - a text panel: operating point, friction, mesh frequency, pairs in contact.

The default blueprint (``blueprint()``) shows the time series over the last ``WINDOW`` before the
time cursor (zoom out in the viewer for longer spans), the mesh zone and the whole pair in tabs,
the spectra and the state, and follows the newest data.

Time: the timeline ``ros_time`` carries the ROS stamps (a timestamp in real time, a duration
from 0 in simulated time and offline), the same instants as the published header stamps.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from collections.abc import Callable

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from ..core import GearSystem
from ..core.analysis import amplitude_spectrum
from ..core.block import Block, BlockRecord
from ..core.channels import CHANNELS, unit_of, view_groups
from ..core.faults import describe_fault
from ..engine import RunBlock, RunContext
from .gear_drawing import GearDrawing
from .targets import DECIMATIONS, parse_target

__all__ = [
    "DECIMATIONS", "GROUPS", "RerunSettings", "RerunSink", "blueprint", "channels_read", "open_recording",
]

TIMELINE = "ros_time"
WINDOW = 0.25  # [s] of time series shown before the time cursor in the default layout
# the time-series panels (signals/<group>), from the channel registry
GROUPS: tuple[str, ...] = tuple(dict.fromkeys(c.view for c in CHANNELS.values() if c.view))
MAIN_GROUPS = ("probes", "bearing_forces", "dte", "mesh_forces")  # shown at once; the rest in tabs
_TITLES = {
    "dte": "DTE",
    "mu_in_force": "Friction coefficient in force",
    "sensor_probes": "Probe gap voltages",
}
SPECTRUM_CHANNELS = ("dte", "pinion_x", "pinion_y", "pinion_bearing_fy")
# drawing frame [m] -> screen [mm]; Rerun's 2-D y axis points down, the drawing's up
SCREEN = np.array([1e3, -1e3])
FRICTION_ARROW_GAIN = 5.0  # friction arrows are drawn this much longer than normal-force arrows
_COLOURS = [(31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189), (140, 86, 75)]


@dataclasses.dataclass(frozen=True)
class RerunSettings:
    rate: float = 1000.0  # time-series rate after decimation [Hz] (buckets per second)
    decimation: str = "minmax"  # minmax | stride | none
    flush_period: float = 0.1  # stream time between send_columns batches [s]
    spectrum_period: float = 2.0  # stream time between spectra [s]
    spectrum_window: float = 1.0  # samples per spectrum [s]
    gear_rate: float = 10.0  # gear-view frames per second of stream time

    def __post_init__(self) -> None:
        if self.decimation not in DECIMATIONS:
            raise ValueError(
                f"rerun decimation = {self.decimation!r} is not allowed; allowed: {', '.join(DECIMATIONS)}"
            )
        for name, low in (("rate", 1.0), ("flush_period", 1e-3), ("spectrum_period", 0.01),
                          ("spectrum_window", 1e-3), ("gear_rate", 0.01)):  # fmt: skip
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= low):
                raise ValueError(f"rerun {name} = {value!r} is not allowed; allowed: >= {low}")

    def bucket(self, sample_rate: float) -> int:
        """Samples per decimation bucket (1: every sample)."""
        if self.decimation == "none":
            return 1
        return max(1, round(sample_rate / self.rate))


def decimate(times_ns: np.ndarray, values: np.ndarray, n: int, how: str) -> tuple[np.ndarray, np.ndarray]:
    """Decimate (k,) times and (k, m) values by buckets of n whole samples (k % n == 0)."""
    if n == 1 or how == "none":
        return times_ns, values
    if how == "stride":
        return times_ns[::n], values[::n]
    k, m = values.shape
    b = values.reshape(k // n, n, m)
    i_min, i_max = b.argmin(axis=1), b.argmax(axis=1)
    first = np.where(i_min <= i_max, i_min, i_max)
    second = np.where(i_min <= i_max, i_max, i_min)
    rows = np.arange(k // n)[:, None]
    out = np.empty((2 * (k // n), m))
    out[0::2] = b[rows, first, np.arange(m)]
    out[1::2] = b[rows, second, np.arange(m)]
    t0 = times_ns[::n]
    half = (times_ns[n // 2] - times_ns[0]) if n > 1 else 0
    t = np.empty(2 * t0.size, dtype=np.int64)
    t[0::2], t[1::2] = t0, t0 + half
    return t, out


def _title(group: str) -> str:
    units = {c.unit for c in CHANNELS.values() if c.view == group}
    name = _TITLES.get(group, group.replace("_", " ").capitalize())
    return name if units == {"1"} or len(units) != 1 else f"{name} [{units.pop()}]"


def blueprint(groups=tuple(GROUPS), mesh_zone: tuple[tuple[float, float], tuple[float, float]] | None = None
              ) -> rrb.Blueprint:  # fmt: skip
    """The default layout: time series on the left, the gear pair, spectra and state on the right."""
    main = [g for g in MAIN_GROUPS if g in groups]
    more = [g for g in groups if g not in MAIN_GROUPS]
    # the last WINDOW seconds before the time cursor: a few mesh cycles, so waveforms show
    window = rrb.VisibleTimeRange(TIMELINE, start=rrb.TimeRangeBoundary.cursor_relative(seconds=-WINDOW),
                                  end=rrb.TimeRangeBoundary.cursor_relative())  # fmt: skip

    def view(g: str) -> rrb.TimeSeriesView:
        return rrb.TimeSeriesView(origin=f"signals/{g}", name=_title(g), time_ranges=window)

    series = [view(g) for g in main]
    if more:
        series.append(rrb.Tabs(*[view(g) for g in more]))
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(*series),
            rrb.Vertical(
                rrb.Tabs(
                    rrb.Spatial2DView(
                        origin="gears",
                        name="Mesh zone [mm]",
                        visual_bounds=rrb.VisualBounds2D(x_range=mesh_zone[0], y_range=mesh_zone[1])
                        if mesh_zone
                        else None,
                    ),
                    rrb.Spatial2DView(origin="gears", name="Gear pair [mm]"),
                ),
                rrb.Spatial2DView(origin="spectra", name="Spectra [kHz, dB]"),
                rrb.TextDocumentView(origin="state", name="State"),
                row_shares=[4, 3, 2],
            ),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(timeline=TIMELINE, play_state="following", state="collapsed"),
        collapse_panels=True,
    )


def open_recording(
    target: str,
    system: GearSystem,
    *,
    application_id: str = "geardyn",
    recording_id: str | None = None,
    groups=tuple(GROUPS),
) -> tuple[rr.RecordingStream, object]:
    """A recording stream sending to ``target``: ``spawn`` (a local viewer), ``connect`` or
    ``connect:URL`` (a running viewer; default rerun+http://127.0.0.1:9876/proxy), ``serve`` or
    ``serve:HOST:PORT`` (the web viewer, bound to 127.0.0.1:9090 unless told otherwise), or a
    path ending in ``.rrd`` (saved). Returns the stream and a handle to close (a served
    viewer's process) or None."""
    rec = rr.RecordingStream(application_id, recording_id=recording_id)
    (x0, x1), (y0, y1) = GearDrawing(system).mesh_zone(scale=1e3)
    bp = blueprint(groups, mesh_zone=((x0, x1), (-y1, -y0)))
    kind, where = parse_target(target)
    extra = None
    if kind == "rrd":
        rec.save(where, default_blueprint=bp)
    elif kind == "spawn":
        _viewer_on_path()
        try:
            rec.spawn(default_blueprint=bp)
        except RuntimeError as err:
            first = str(err).splitlines()[0]
            raise ValueError(f"rerun target spawn: could not start the Rerun viewer ({first})") from None
    elif kind == "connect":
        rec.connect_grpc(where, default_blueprint=bp)
    else:
        extra = _serve(*where, rec, bp)
    return rec, extra


def _viewer_on_path() -> None:
    """The ``rerun`` viewer installed beside this Python (the venv's bin/) is found even when
    the venv is not activated."""
    import os
    import sys
    from pathlib import Path

    here = str(Path(sys.executable).parent)
    if here not in os.environ.get("PATH", "").split(os.pathsep):
        os.environ["PATH"] = here + os.pathsep + os.environ.get("PATH", "")


def _serve(host: str, port: int, rec: rr.RecordingStream, bp) -> object:
    """The web viewer from the ``rerun`` executable (it binds where it is told: localhost by
    default), with this stream connected to its gRPC proxy."""
    import socket
    import subprocess
    import sys
    import time

    _viewer_on_path()
    exe = "rerun"
    with socket.socket() as s:  # a free port for the gRPC proxy
        s.bind(("127.0.0.1", 0))
        grpc_port = s.getsockname()[1]
    proc = subprocess.Popen(
        [exe, "--serve-web", "--bind", host, "--web-viewer-port", str(port), "--port", str(grpc_port)],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    for _ in range(100):
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", grpc_port)) == 0:
                break
        time.sleep(0.05)
    rec.connect_grpc(f"rerun+http://127.0.0.1:{grpc_port}/proxy", default_blueprint=bp)
    print(f"geardyn: Rerun web viewer at http://{host}:{port}", file=sys.stderr)
    return proc


def channels_read(names) -> list[str]:
    """Of the channels ``names``, those :meth:`RerunSink.log_block` reads (in their order): the
    panels', the spectra's, and the gear drawing's (what a process of its own is sent)."""
    panels = {c for group in view_groups(names).values() for c in group}
    drawing = {"mesh_phase", "mesh_cycle"}
    return [c for c in names if c in panels or c in SPECTRUM_CHANNELS or c in drawing
            or (c.startswith("pair") and c.endswith(("_normal_load", "_friction_force")))]  # fmt: skip


class RerunSink:
    """Logs blocks of one run to a Rerun recording. ``time_kind``: ``duration`` (stamps from
    0: simulated time, offline) or ``timestamp`` (ns since the epoch: real time)."""

    def __init__(self, system: GearSystem, rec: rr.RecordingStream, settings: RerunSettings | None = None,
                 *, time_kind: str = "duration",
                 natural_frequencies: Callable[[BlockRecord], tuple] | None = None) -> None:  # fmt: skip
        self.system = system
        # [Hz] marked on the spectra: the record's model's, unless told how (a record without its model)
        self._natural = natural_frequencies or (lambda record: record.natural_frequencies)
        self.rec = rec
        self.s = settings or RerunSettings()
        self.time_kind = time_kind
        self.drawing = GearDrawing(system)
        self._fs = 1.0
        self._groups: dict[str, tuple[str, ...]] | None = None
        self._buf_t: list[np.ndarray] = []
        self._buf: dict[str, list[np.ndarray]] = {}
        self._pending = 0
        self._spec: dict[str, deque] = {}
        self._next_spectrum = None
        self._last: tuple[Block, int] | None = None
        self._next_frame = None
        self._next_state = None
        self._next_t0: int | None = None  # [ns] the stamp of a block that follows the last one logged
        self.logged_samples = 0  # samples handed in (before decimation)

    # ---- time -----------------------------------------------------------------------------
    def _index(self, t_ns: np.ndarray) -> rr.TimeColumn:
        kind = "timedelta64[ns]" if self.time_kind == "duration" else "datetime64[ns]"
        return rr.TimeColumn(TIMELINE, **{self.time_kind: np.asarray(t_ns, dtype="int64").astype(kind)})

    def _set_time(self, t_ns: int) -> None:
        value = (
            np.timedelta64(int(t_ns), "ns")
            if self.time_kind == "duration"
            else np.datetime64(int(t_ns), "ns")
        )
        self.rec.set_time(TIMELINE, **{self.time_kind: value})

    # ---- the sink protocol ------------------------------------------------------------------
    def open(self, run: RunContext) -> None:
        pass

    def write(self, rb: RunBlock) -> None:
        self.log_block(rb.block, rb.stamp_ns)

    # ---- blocks ---------------------------------------------------------------------------
    def log_block(self, block: Block, stamp_ns: int) -> None:
        """One block (with its record); ``stamp_ns`` is the ROS time of its first sample."""
        fs = self._fs = block.sample_rate
        if self._groups is None:
            self._groups = view_groups(block.channels)
            self._log_static(block)
        t = int(stamp_ns) + np.round(np.arange(block.n) * (1e9 / fs)).astype(np.int64)
        if self._next_t0 is not None and abs(int(stamp_ns) - self._next_t0) * fs > 0.5e9:
            self._after_gap()
        self._next_t0 = int(stamp_ns) + round(block.n * 1e9 / fs)
        self._buf_t.append(t)
        for names in self._groups.values():
            for c in names:
                self._buf.setdefault(c, []).append(np.asarray(block[c], dtype=float))
        self._pending += block.n
        self.logged_samples += block.n
        if self._pending / fs >= self.s.flush_period - 1e-12:
            self.flush()
        self._spectra(block, t)
        self._gears(block, t)
        self._state(block, t[0])

    def flush(self) -> None:
        """Send the buffered samples (whole decimation buckets; the rest waits)."""
        if not self._buf_t or self._groups is None:
            return
        t = np.concatenate(self._buf_t)
        n = self.s.bucket(self._fs)
        whole = (t.size // n) * n
        if whole == 0:
            return
        for g, names in self._groups.items():
            data = np.column_stack([np.concatenate(self._buf[c]) for c in names])
            td, vd = decimate(t[:whole], data[:whole], n, self.s.decimation)
            values = vd if vd.shape[1] > 1 else vd[:, 0]
            self.rec.send_columns(f"signals/{g}", indexes=[self._index(td)],
                                  columns=rr.Scalars.columns(scalars=values))  # fmt: skip
            for c, col in zip(names, data[whole:].T, strict=True):
                self._buf[c] = [col] if col.size else []
        self._buf_t = [t[whole:]] if whole < t.size else []
        self._pending = t.size - whole

    def _after_gap(self) -> None:
        """Blocks were left out before this one (the node drops them from a view that is behind):
        nothing spans the gap — the samples of a decimation bucket not yet whole are let go, the
        spectra start again from this block's samples, and the gear view resumes at this block."""
        self.flush()
        self._buf_t, self._buf, self._pending = [], {}, 0
        self._spec.clear()
        self._next_spectrum = self._next_frame = None

    def close(self) -> None:
        """Send what is buffered, and a last spectrum of the end of the run."""
        self.flush()
        if self._last is not None and self._spec:
            self._log_spectra(*self._last)
        self.rec.flush()

    # ---- static parts -------------------------------------------------------------------------
    def _log_static(self, block: Block) -> None:
        rec = self.rec
        for g, names in self._groups.items():
            rec.log(f"signals/{g}", rr.SeriesLines(names=[f"{c} [{unit_of(c)}]" for c in names],
                                                   colors=[_COLOURS[i % 6] for i in range(len(names))]),
                    static=True)  # fmt: skip
        d = self.drawing
        mm = SCREEN
        pts = d.path_points
        loa = rr.LineStrips2D([np.array([pts["X"], pts["Y"]]) * mm], colors=[(120, 120, 120)], radii=[0.08])
        rec.log("gears/line_of_action", loa, static=True)
        points = np.array(list(pts.values())) * mm
        marks = rr.Points2D(points, labels=list(pts), colors=[(90, 90, 90)], radii=[0.35])
        rec.log("gears/path_points", marks, static=True)
        g = d.geometry
        circles = []
        for centre, r in (((0.0, 0.0), g.r_bp), ((g.centre_distance, 0.0), g.r_bg)):
            a = np.linspace(0, 2 * np.pi, 181)
            circles.append(np.column_stack([centre[0] + r * np.cos(a), centre[1] + r * np.sin(a)]) * mm)
        rec.log(
            "gears/base_circles",
            rr.LineStrips2D(circles, colors=[(200, 200, 200)], radii=[0.05]),
            static=True,
        )

    # ---- spectra ------------------------------------------------------------------------------
    def _spectra(self, block: Block, t: np.ndarray) -> None:
        fs = block.sample_rate
        keep = max(8, round(self.s.spectrum_window * fs))
        for c in SPECTRUM_CHANNELS:
            if c in block.channels:
                buf = self._spec.setdefault(c, deque())
                buf.append(np.array(block[c], dtype=float))  # a copy: a view keeps the whole block table
                total = sum(x.size for x in buf)
                while buf and total - buf[0].size >= keep:
                    total -= buf.popleft().size
        self._last = (block, int(t[-1]))
        if self._next_spectrum is None:  # the first one early (0.25 s of data), then periodically
            self._next_spectrum = t[0] + round(
                min(self.s.spectrum_window, self.s.spectrum_period, 0.25) * 1e9
            )
        if t[-1] >= self._next_spectrum and self._spec:
            self._next_spectrum = t[-1] + round(self.s.spectrum_period * 1e9)
            self._log_spectra(block, int(t[-1]))

    def _log_spectra(self, block: Block, t_ns: int) -> None:
        fs = block.sample_rate
        keep = max(8, round(self.s.spectrum_window * fs))
        self._set_time(t_ns)
        f_m = block.record.mesh_frequency
        f_max = min(fs / 2, 6.5 * f_m)
        height = 1.2
        for i, (c, buf) in enumerate(self._spec.items()):
            x = np.concatenate(list(buf))[-keep:]
            f, amp = amplitude_spectrum(x, fs)
            sel = f <= f_max
            peak = amp[sel].max() if amp[sel].size and amp[sel].max() > 0 else 1.0
            level = np.clip((20 * np.log10(np.maximum(amp[sel], 1e-300) / peak) + 60) / 60, 0, 1)
            y = -(i * height + level)
            trace = rr.LineStrips2D(
                [np.column_stack([f[sel] / 1e3, y])],
                colors=[_COLOURS[i % 6]],
                radii=[0.004],
                labels=[f"{c} (peak {peak:.3g} {unit_of(c)})"],
            )
            self.rec.log(f"spectra/{c}", trace)
        bottom, top = -len(self._spec) * height, 0.1
        orders = [k for k in range(1, 7) if k * f_m <= f_max]
        self.rec.log("spectra/mesh_harmonics", rr.LineStrips2D(
            [np.array([[k * f_m / 1e3, bottom], [k * f_m / 1e3, top]]) for k in orders],
            labels=[f"{k} f_m" for k in orders], colors=[(170, 170, 170)], radii=[0.002]))  # fmt: skip
        nat = [fn for fn in self._natural(block.record) if fn <= f_max]
        self.rec.log("spectra/natural_frequencies", rr.LineStrips2D(
            [np.array([[fn / 1e3, bottom], [fn / 1e3, top + 0.15]]) for fn in nat],
            labels=[f"{fn:.0f} Hz" for fn in nat], colors=[(214, 39, 40)], radii=[0.002]))  # fmt: skip

    # ---- the gear pair ------------------------------------------------------------------------
    def _gears(self, block: Block, t: np.ndarray) -> None:
        if "mesh_phase" not in block.channels:
            return
        period = round(1e9 / self.s.gear_rate)
        if self._next_frame is None:
            self._next_frame = int(t[0])
        fs = block.sample_rate
        d, mm = self.drawing, SCREEN
        g = d.geometry
        rec: BlockRecord = block.record
        offsets = self.system.stiffness.slot_offsets
        while self._next_frame <= t[-1]:
            k = min(round((self._next_frame - t[0]) * fs / 1e9), block.n - 1)
            self._next_frame += period
            u = float(block["mesh_phase"][k]) * g.base_pitch + offsets  # each pair slot from A
            loads = np.array([block[f"pair{i}_normal_load"][k] for i in range(u.size)])
            frictions = np.array([block[f"pair{i}_friction_force"][k] for i in range(u.size)])
            self._set_time(int(t[k]))
            pinion, gear = d.outlines(g.L_XA + float(u[-1]))  # teeth repeat every base pitch
            log = self.rec.log
            log("gears/pinion", rr.LineStrips2D([pinion * mm], colors=[(31, 119, 180)], radii=[0.06]))
            log("gears/gear", rr.LineStrips2D([gear * mm], colors=[(255, 127, 14)], radii=[0.06]))
            on = loads > 0
            pts = d.point(g.L_XA + u[on]) * mm
            tp, tg = self._teeth(block, k)
            faulty = self._faulty_slots(rec, tp, tg)
            labels = [f"pinion {tp[i]} / gear {tg[i]}{' (fault)' if faulty[i] else ''}: {w:.0f} N"
                      for i, w in zip(np.flatnonzero(on), loads[on], strict=True)]  # fmt: skip
            colors = [(148, 0, 211) if faulty[i] else (214, 39, 40) for i in np.flatnonzero(on)]
            log("gears/contacts", rr.Points2D(pts, radii=[0.5], colors=colors, labels=labels))
            scale = 0.35 * (g.L_XD - g.L_XA) * 1e3 / max(rec.static_mesh_load, 1e-9)  # mm per N
            normal = np.outer(loads[on], d.e * SCREEN / 1e3) * scale
            log("gears/normal_forces", rr.Arrows2D(origins=pts, vectors=normal, colors=[(214, 39, 40)],
                                                   radii=[0.12]))  # fmt: skip
            friction = np.outer(frictions[on], d.n * SCREEN / 1e3) * scale * FRICTION_ARROW_GAIN
            log("gears/friction_forces", rr.Arrows2D(origins=pts, vectors=friction, colors=[(44, 160, 44)],
                                                     radii=[0.1]))  # fmt: skip

    def _teeth(self, block: Block, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Physical pinion and gear tooth of every pair slot at sample k (-1: not known)."""
        n = self.system.stiffness.slot_offsets.size
        if "mesh_cycle" not in block.channels:
            return np.full(n, -1), np.full(n, -1)
        return self.system.slot_teeth(int(block["mesh_cycle"][k]))

    @staticmethod
    def _faulty_slots(rec: BlockRecord, tp: np.ndarray, tg: np.ndarray) -> np.ndarray:
        out = np.zeros(tp.size, dtype=bool)
        for f in rec.faults:
            if f.get("tooth", -1) >= 0:
                out |= (tp if f["gear"] == "pinion" else tg) == f["tooth"]
        return out

    # ---- state text ---------------------------------------------------------------------------
    def _state(self, block: Block, t0: int) -> None:
        if self._next_state is not None and t0 < self._next_state:
            return
        self._next_state = t0 + 500_000_000
        rec: BlockRecord = block.record
        ratio = self.system.geometry.gear_ratio
        pairs = rec.pairs_in_contact
        text = "\n".join([
            f"**{self.system.config.name}** ({rec.model})",
            "",
            f"- pinion speed {rec.speed:.2f} rad/s ({rec.speed * 30 / math.pi:.0f} rpm), "
            f"gear {rec.speed / ratio:.2f} rad/s",
            f"- pinion torque {rec.torque:.3f} N m (gear {rec.torque * ratio:.2f} N m)",
            f"- oil {rec.oil_temp_c:.1f} degC, friction {rec.friction_law}, mean mu {rec.mu_mean:.4f}",
            f"- mesh frequency {rec.mesh_frequency:.1f} Hz",
            f"- pairs in contact: {sum(map(bool, pairs))} ({', '.join(str(int(p)) for p in pairs)})",
        ])  # fmt: skip
        if rec.mesh_cycle >= 0:
            teeth = [f"{a}/{b}" for a, b in rec.teeth_in_contact()]
            text += f"\n- teeth in contact (pinion/gear): {', '.join(teeth)}"
        for f in rec.faults:
            text += f"\n- fault: {describe_fault(f)}"
        self._set_time(int(t0))
        self.rec.log("state", rr.TextDocument(text, media_type=rr.MediaType.MARKDOWN))
