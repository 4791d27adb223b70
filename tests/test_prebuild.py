"""Real time: new operating points' discretisations built in a second process (engine.prebuild)."""

from __future__ import annotations

import contextlib
import dataclasses
import itertools
import math
import time
from multiprocessing import shared_memory

import numpy as np
import pytest

from geardyn_ros.core import GearSystem, OperatingCondition, load_example
from geardyn_ros.core.config import ToothFault
from geardyn_ros.core.stepper import NEARBY
from geardyn_ros.engine import Engine, RunSettings, Schedule, SetPoints
from geardyn_ros.engine.prebuild import ProcessBuilder

CRACK = ToothFault(kind="root_crack", gear="pinion", tooth=3, crack_depth_m=0.001)


def _run_with_builder(system, base, targets, settings):
    """Blocks of an engine whose set-point moves to each target in turn, each held until in force."""
    setpoints = SetPoints(base, block_seconds=settings.block_seconds)
    builder = ProcessBuilder(system.config)
    try:
        engine = Engine(system, settings, setpoints, builder=builder)
        blocks = [engine.step()]
        for target in targets:
            setpoints.set(target)
            blocks.append(engine.step())
            # a build cannot be ready in the block that asks for it: the point in force holds, with a
            # new torque at once (the interim point: the stiffness and friction of the load in force)
            held = blocks[-2].op
            if abs(target.torque - held.torque) > NEARBY * held.torque:  # (a step: a small move waits too)
                held = dataclasses.replace(held, torque=target.torque, stiffness_torque=system.mesh_torque(held))
            assert blocks[-1].op == held
            deadline = time.monotonic() + 60.0
            while blocks[-1].op != target and time.monotonic() < deadline:
                time.sleep(0.005)
                blocks.append(engine.step())
            assert blocks[-1].op == target
        blocks += [engine.step() for _ in range(2)]
    finally:
        builder.close()
    return blocks


@pytest.mark.parametrize("faults", [(), (CRACK,)], ids=["healthy", "cracked"])
def test_the_operating_point_holds_until_built_and_the_record_replays_the_run(faults):
    system = GearSystem.from_config(load_example("example_ii_b"))
    base = OperatingCondition.from_config(system.config, tooth_faults=faults)
    settings = RunSettings(block_duration=0.005)
    targets = [dataclasses.replace(base, speed=0.9 * base.speed, torque=1.2 * base.torque),
               dataclasses.replace(base, speed=1.05 * base.speed)]  # fmt: skip
    blocks = _run_with_builder(system, base, targets, settings)
    ops = [b.op for b in blocks]
    assert ops[0] == base
    assert ops[-1] == targets[-1]
    assert targets[0] in ops
    # what was in force, block by block, is what a recording keeps; replayed offline it is the same run
    history = [{"block": b.index, **b.op.as_dict()} for i, b in enumerate(blocks) if i and b.op != ops[i - 1]]
    replay = Engine(GearSystem.from_config(system.config), settings, Schedule(base, history=history))
    for b in blocks:
        r = replay.step()
        assert r.op == b.op
        for name in ("dte", "mesh_normal_force", "pinion_bearing_fx", "gear_bearing_fy", "pinion_rotation_angle"):
            np.testing.assert_allclose(r.block[name], b.block[name], rtol=1e-9, atol=1e-12 * np.abs(b.block[name]).max())


@contextlib.contextmanager
def _engine_with_builder(example: str = "example_ii_b", **point):
    """(engine, its set-points, the starting point) of 5 ms blocks with a builder process."""
    system = GearSystem.from_config(load_example(example))
    base = OperatingCondition.from_config(system.config, **point)
    settings = RunSettings(block_duration=0.005)
    setpoints = SetPoints(base, block_seconds=settings.block_seconds)
    builder = ProcessBuilder(system.config)
    try:
        yield Engine(system, settings, setpoints, builder=builder), setpoints, base
    finally:
        builder.close()


def test_a_block_may_wait_for_the_build_in_progress():
    """With a wait (a paced block's slack), the block that asks for a new point takes it once the
    builder has it, instead of holding the old one; ``waited`` says how long it waited."""
    with _engine_with_builder() as (engine, setpoints, base):
        engine.step()
        target = dataclasses.replace(base, torque=1.3 * base.torque)
        setpoints.set(target)
        rb = engine.step(wait=60.0)  # generous: a loaded machine may take long; it returns once built
        assert rb.op == target
        assert 0.0 < engine.stepper.waited < 60.0
        assert engine.step().op == target
        assert engine.stepper.waited == 0.0


def test_the_arrays_come_back_through_shared_memory_and_the_segment_goes():
    from geardyn_ros.engine.prebuild import _from_shared, _to_shared

    big = np.arange(40_000, dtype=float).reshape(200, 200)
    small = np.ones(3)
    result = {((), None): {"P": big.copy(), "kS": small.copy(), "uniform_step": 256}}
    name, pooled, packed = _to_shared(result)
    assert name is not None
    assert not pooled
    assert not isinstance(packed[((), None)]["P"], np.ndarray)
    back = _from_shared(name, packed)[((), None)]
    np.testing.assert_array_equal(back["P"], big)
    np.testing.assert_array_equal(back["kS"], small)
    assert back["uniform_step"] == 256
    with pytest.raises(FileNotFoundError):
        shared_memory.SharedMemory(name=name)


def test_a_result_goes_through_the_nodes_own_segment_when_it_fits_and_that_segment_stays():
    """A worker writes its result into the segment the job names (mapped once, reused: no pages to
    fault in per result), and a result too large for it into a new one, which then goes."""
    from geardyn_ros.engine.prebuild import _from_shared, _to_shared

    big = np.arange(40_000, dtype=float).reshape(200, 200)
    own = shared_memory.SharedMemory(create=True, size=big.nbytes)
    try:
        for rows in (200, 201):
            arrays = np.arange(rows * 200, dtype=float).reshape(rows, 200)
            name, pooled, packed = _to_shared({((), None): {"P": arrays.copy()}}, into=own.name)
            assert pooled == (rows == 200)
            assert (name == own.name) == pooled
            back = _from_shared(name, packed, own if pooled else None)[((), None)]
            np.testing.assert_array_equal(back["P"], arrays)
            assert back["P"].base is None  # a copy: the segment is reused
        assert shared_memory.SharedMemory(name=own.name).size >= big.nbytes  # still there
        with pytest.raises(FileNotFoundError):
            shared_memory.SharedMemory(name=name)  # the new one, gone
    finally:
        from geardyn_ros.engine import prebuild

        attached = prebuild._ATTACHED.pop(own.name, None)
        if attached is not None:
            attached.close()
        own.close()
        own.unlink()


def _counting_builds(monkeypatch):
    """The discretisations built in this process (not the builder's)."""
    from geardyn_ros.core import stepper

    built = []
    build = stepper.DiscreteCycle.build.__func__

    def counted(cls, model, **kwargs):
        built.append(model.regime)
        return build(cls, model, **kwargs)

    monkeypatch.setattr(stepper.DiscreteCycle, "build", classmethod(counted))
    return built


def test_near_a_contact_loss_the_builder_brings_the_contact_states_too(monkeypatch):
    """Example II-A at 9 400 rpm and 11.3 N m separates every mesh cycle: a new point nearby needs
    the same contact states, and the builder makes them with it, so none is built on the stepping
    path when the new point takes over."""
    light = {"speed": 9400 * math.pi / 30, "torque": 11.3}
    with _engine_with_builder("example_ii_a", **light) as (engine, setpoints, base):
        for _ in range(4):
            engine.step()
        assert engine.stepper.contact_events > 0
        built = _counting_builds(monkeypatch)
        target = dataclasses.replace(base, speed=1.001 * base.speed)
        setpoints.set(target)
        rb = engine.step(wait=60.0)
        assert rb.op == target
        events = engine.stepper.contact_events
        for _ in range(4):
            engine.step()
        assert engine.stepper.contact_events > events
        assert built == []


def test_an_idle_builder_makes_the_separations_of_the_point_in_force():
    """At a standing point the builder has time: it builds, one by one, the contact states a
    transient would meet first (the drive pairs let go, each alone, then two at once and so on),
    and the stepper caches them."""
    with _engine_with_builder() as (engine, setpoints, base):
        engine.step()
        target = dataclasses.replace(base, torque=1.1 * base.torque)
        setpoints.set(target)
        assert engine.step(wait=60.0).op == target
        drive, coast = engine.stepper._all_drive
        slots = range(len(drive))
        wanted = {(target, (), (tuple(i not in gone for i in slots), coast))
                  for n in slots for gone in itertools.combinations(slots, n + 1)}  # fmt: skip
        assert len(wanted) == 2 ** len(drive) - 1
        deadline = time.monotonic() + 60.0
        while not wanted <= engine.stepper._cache.keys() and time.monotonic() < deadline:
            time.sleep(0.01)
            engine.step()
        assert wanted <= engine.stepper._cache.keys()


class _Requests:
    """A builder that builds nothing and keeps what it was asked for."""

    def __init__(self) -> None:
        self.asked: list[tuple] = []

    def request(self, op, variants, later=()):
        self.asked.append((op, list(variants), list(later)))

    def extras(self):
        return []

    def newest(self, wait=0.0):
        return None


def test_a_step_is_not_kept_waiting_for_the_contact_states_before_it():
    """Near a contact loss, a point close to the one in force (within stepper.NEARBY) is asked for
    with the contact states used lately; a large step only with its drive-contact variants, and
    those states come after it, in the builder's idle time."""
    from geardyn_ros.core import Stepper
    from geardyn_ros.core.stepper import NEARBY

    system = GearSystem.from_config(load_example("example_ii_a"))
    base = OperatingCondition.from_config(system.config, speed=9400 * math.pi / 30, torque=11.3)
    stepper = Stepper(system, base, sample_rate=51200.0)
    for _ in range(3):
        stepper.advance(256)
    assert stepper.contact_events > 0
    stepper.builder = builder = _Requests()
    near = dataclasses.replace(base, torque=(1 + 0.5 * NEARBY) * base.torque)
    far = dataclasses.replace(base, torque=(1 + 2 * NEARBY) * base.torque)
    stepper.prepare(near)
    stepper.prepare(far)
    (_, v_near, _), (_, v_far, later_far) = builder.asked
    assert v_far == [((), None)]
    assert any(regime is not None for _, regime in v_near)
    assert set(v_near[1:]) <= set(later_far)


def test_two_workers_share_a_points_variants_and_hand_them_back_in_the_order_asked():
    """A cracked tooth's new point needs several fault keys built: the two workers build half each,
    and the point comes back whole, each fault key's drive-contact variant (with its tables) in
    the order asked for, as one worker gives it."""
    system = GearSystem.from_config(load_example("example_ii_b"))
    base = OperatingCondition.from_config(system.config, tooth_faults=(CRACK,))
    from geardyn_ros.core import Stepper

    keys = Stepper(system, base)._keys(base)
    assert len(keys) >= 2
    target = dataclasses.replace(base, torque=1.2 * base.torque)
    variants = [(key, None) for key in keys]
    got = {}
    for workers in (2, 1):
        builder = ProcessBuilder(system.config, workers=workers)
        try:
            builder.request(target, variants)
            op, arrays = builder.newest(wait=120.0)
            segments = dict(builder._segments)
            assert sorted(builder._free) == sorted(segments)  # each job's segment back, for the next
        finally:
            builder.close()
        for name in segments:  # and gone with the builder
            with pytest.raises(FileNotFoundError):
                shared_memory.SharedMemory(name=name)
        assert op == target
        assert list(arrays) == variants
        assert all("tables" in a for a in arrays.values())
        got[workers] = arrays
    for v in variants:
        np.testing.assert_array_equal(got[2][v]["P"], got[1][v]["P"])
    with pytest.raises(ValueError, match="workers = 0"):
        ProcessBuilder(system.config, workers=0)


def test_a_build_done_before_its_callback_is_registered_does_not_deadlock():
    """A worker may finish before the builder has registered its callback (the thread that submitted
    it preempted meanwhile): the callback then runs at once, in that thread, and takes the
    builder's lock. So it is registered after the lock is released."""
    import threading
    from concurrent.futures import Future

    system = GearSystem.from_config(load_example("example_ii_b"))
    base = OperatingCondition.from_config(system.config)
    target = dataclasses.replace(base, torque=1.1 * base.torque)
    builder = ProcessBuilder(system.config, workers=1)

    def done_at_once(fn, op, variants, segment):
        future = Future()
        future.set_result((None, False, {v: {"P": np.zeros(1)} for v in variants}))  # (no shared segment)
        return future

    real = builder._pools[0].submit
    builder._pools[0].submit = done_at_once
    try:
        asking = threading.Thread(target=builder.request, args=(target, [((), None)]), daemon=True)
        asking.start()
        asking.join(timeout=10.0)
        assert not asking.is_alive(), "deadlocked"
        op, arrays = builder.newest()
        assert op == target
        assert list(arrays) == [((), None)]
    finally:
        builder._pools[0].submit = real
        builder.close()


def test_a_failed_build_is_raised_to_the_stepping_thread():
    """A build that raises in the worker (here a contact state of the wrong shape) is not lost: the
    next ``newest`` raises it, and so does every later request."""
    system = GearSystem.from_config(load_example("example_ii_b"))
    base = OperatingCondition.from_config(system.config)
    builder = ProcessBuilder(system.config, workers=1)
    try:
        builder.request(dataclasses.replace(base, torque=1.1 * base.torque), [((), ((True,), ()))])
        with pytest.raises(ValueError, match="regime"):
            builder.newest(wait=60.0)
        with pytest.raises(ValueError, match="regime"):
            builder.request(base, [((), None)])
    finally:
        builder.close()


def test_the_stepping_thread_is_not_kept_waiting_while_a_result_is_taken_in(monkeypatch):
    """Taking a finished build's arrays out of shared memory (megabytes with a tooth fault) runs in the
    pool's thread without the builder's lock: the stepping thread's ``request`` and ``newest`` go
    on meanwhile (measured: they had waited up to 7 ms for it, a late block)."""
    import threading

    from geardyn_ros.engine import prebuild

    system = GearSystem.from_config(load_example("example_ii_b"))
    base = OperatingCondition.from_config(system.config)
    builder = ProcessBuilder(system.config, workers=1)
    copying, release = threading.Event(), threading.Event()
    real = prebuild._from_shared

    def slow_copy(*args):
        copying.set()
        release.wait(30.0)
        return real(*args)

    monkeypatch.setattr(prebuild, "_from_shared", slow_copy)
    try:
        builder.request(dataclasses.replace(base, torque=1.1 * base.torque), [((), None)])
        assert copying.wait(60.0)
        t0 = time.monotonic()
        builder.request(dataclasses.replace(base, torque=1.2 * base.torque), [((), None)])
        assert builder.newest() is None  # (not finished: its arrays are still being taken in)
        assert time.monotonic() - t0 < 10.0, "request and newest waited for the copy"
        release.set()
        op, _ = builder.newest(wait=60.0)
        assert op == dataclasses.replace(base, torque=1.1 * base.torque)
    finally:
        release.set()
        builder.close()
