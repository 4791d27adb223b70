import pytest

from geardyn_ros.core import GearSystem, OperatingCondition, load_example


@pytest.fixture(scope="session")
def systems():
    """The three built-in examples, built once."""
    return {name: GearSystem.from_config(load_example(name)) for name in ("example_i", "example_ii_a", "example_ii_b")}


def default_op(system, **kw) -> OperatingCondition:
    d = system.config.operating_point
    args = dict(speed=d.pinion_speed_rad_per_s, torque=d.pinion_torque_n_m, oil_temp_c=d.oil_temperature_c)
    args.update(kw)
    return OperatingCondition(**args)


@pytest.fixture
def status_sink():
    """A sink that keeps the last block and every run status it is given (``seen``)."""
    from geardyn_ros.engine import Collector

    class Statuses(Collector):
        def __init__(self):
            super().__init__(keep=1)
            self.seen = []

        def status(self, st):
            self.seen.append(st)

    return Statuses()


@pytest.fixture(scope="session", autouse=True)
def _cache_dir(tmp_path_factory):
    """The tests' caches (``core/disk_cache``) in a folder of their own, not the user's: shared by
    the session's tests and the commands they start."""
    import os

    os.environ["GEARDYN_CACHE_DIR"] = str(tmp_path_factory.mktemp("cache"))
