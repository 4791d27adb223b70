"""The on-disk store of arrays between runs (``core/disk_cache``) and the speed families' use of it."""

import dataclasses
import math
import os
import time

import numpy as np
import pytest

from geardyn_ros.core import OperatingCondition, disk_cache
from geardyn_ros.core.disk_cache import ArrayStore, cache_dir, fingerprint


def test_cache_dir_follows_the_environment(monkeypatch, tmp_path):
    monkeypatch.setenv("GEARDYN_CACHE_DIR", str(tmp_path / "here"))
    assert cache_dir() == tmp_path / "here"
    for off in ("off", "", "0", "None"):
        monkeypatch.setenv("GEARDYN_CACHE_DIR", off)
        assert cache_dir() is None
        assert ArrayStore.default("x") is None
    monkeypatch.delenv("GEARDYN_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache_dir() == tmp_path / "xdg" / "geardyn_ros"
    monkeypatch.setenv("GEARDYN_CACHE_BYTES", "lots")
    with pytest.raises(ValueError, match="GEARDYN_CACHE_BYTES = 'lots' is not allowed; allowed: a number"):
        ArrayStore(tmp_path, "x")


def test_arrays_come_back_as_they_went_in_and_a_damaged_entry_is_missing(tmp_path):
    store = ArrayStore(tmp_path, "x")
    arrays = [np.arange(12.0).reshape(3, 4).T, np.array(2.5), np.zeros((2, 0))]  # (not contiguous, 0-d, empty)
    assert store.get(("a", 1.0), 3) is None
    store.put(("a", 1.0), arrays)
    back = store.get(("a", 1.0), 3)
    assert all(np.array_equal(a, b) and a.shape == b.shape for a, b in zip(arrays, back, strict=True))
    assert store.get(("a", 1.0 + 1e-16 * 4), 3) is None  # (a name is exact)
    assert store.get(("a", 1.0), 2) is None  # (not what was stored: gone)
    store.put(("a", 1.0), arrays)
    (path,) = store.dir.iterdir()
    path.write_bytes(path.read_bytes()[:100])  # truncated
    assert store.get(("a", 1.0), 3) is None
    assert not path.exists()


def test_the_store_keeps_within_its_bytes_the_least_recently_used_going_first(tmp_path):
    store = ArrayStore(tmp_path, "x", max_bytes=5 * 8200)  # five entries of 1000 doubles
    for i in range(5):
        store.put((i,), [np.full(1000, float(i))])
        os.utime(store._path((i,)), (1000.0 + i, 1000.0 + i))  # (mtimes apart)
    assert store.get((0,), 1) is not None  # 0 is now the most recently used
    store.put((5,), [np.full(1000, 5.0)])
    kept = [i for i in range(6) if store.get((i,), 1) is not None]
    assert kept == [0, 3, 4, 5]  # over the bound: down to 90 % of it, 1 and 2 first


def test_a_read_marks_an_entry_used_only_if_it_was_not_lately(tmp_path):
    """A read sets the entry's time (the least recently used go first) if it was set more than
    ``_TOUCH_SECONDS`` ago: not a system call at every read."""
    store = ArrayStore(tmp_path, "x")
    store.put(("a",), [np.ones(3)])
    path = store._path(("a",))
    recent = time.time() - 0.5 * disk_cache._TOUCH_SECONDS
    os.utime(path, (recent, recent))
    assert store.get(("a",), 1) is not None
    assert path.stat().st_mtime == recent
    os.utime(path, (1000.0, 1000.0))
    assert store.get(("a",), 1) is not None
    assert path.stat().st_mtime > recent


def test_the_first_write_removes_other_fingerprints_and_an_unwritable_folder_is_reported_once(tmp_path):
    old = tmp_path / "x" / "0123456789abcdef0123"
    old.mkdir(parents=True)
    (old / "stale.npy").write_bytes(b"old")
    store = ArrayStore(tmp_path, "x")
    assert store.dir.name == fingerprint() != old.name
    store.put(("a",), [np.ones(3)])
    assert not old.exists()
    assert store.get(("a",), 1) is not None
    blocked = tmp_path / "file"
    blocked.write_text("not a folder")
    store = ArrayStore(blocked, "x")
    with pytest.warns(RuntimeWarning, match="cannot be written"):
        store.put(("a",), [np.ones(3)])
    store.put(("b",), [np.ones(3)])  # (no second warning, no error)
    assert store.get(("a",), 1) is None


def test_speed_family_members_from_the_store_give_the_points_of_built_ones_bit_for_bit(ii_b, tmp_path):
    """A second run's families take every member and spectral radius from the store and build none,
    and its points are those of the first run exactly."""
    from geardyn_ros.core.speed_family import SpeedFamilies

    a = OperatingCondition.from_config(ii_b.config, speed=3000 * math.pi / 30, acceleration=100.0)
    points = [dataclasses.replace(a, speed=a.speed * (1 + 0.004 * i)) for i in range(1, 6)]

    reads = []

    def discs():
        store = ArrayStore(tmp_path, "speed_families")
        get = store.get
        store.get = lambda name, count: reads.append(name[3]) or get(name, count)
        families = SpeedFamilies(ii_b, store=store)
        out = [families.disc(p, (), q) for q, p in zip([a, *points], points, strict=False)]
        return families, out

    first, built = discs()
    reads.clear()
    second, loaded = discs()
    assert first.built >= 4
    assert first.loaded == 0
    assert second.built == 0
    assert second.loaded == first.built
    assert reads.count("radii") == 1  # (the family's spectral radii in one entry)
    assert reads.count("member") == second.loaded
    for x, y in zip(built, loaded, strict=True):
        x.complete(), y.complete()
        for name in ("P", "C", "s_nodes", "kS", "musS", "musE", "balance"):
            assert np.array_equal(getattr(x, name), getattr(y, name)), name


@pytest.fixture(scope="module")
def ii_b(systems):
    return systems["example_ii_b"]
