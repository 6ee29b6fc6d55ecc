"""The content-addressed cache of the assembled ICP model (tongue_fem.anatomy.icp_cache).

The mechanics (hit, miss, damaged or foreign entries, cache off, unwritable folder, atomic write)
are tested with the built-in tongue standing in for the ICP model; the ICP tests (skipped when the
model is absent) check that a cached load gives the arrays of a fresh assembly, in the same order.
"""
import numpy as np
import pytest

from tongue_fem.anatomy import icp, icp_cache
from tongue_fem.anatomy.builtin import builtin_tongue
from tongue_fem.anatomy.io import anatomy_to_arrays


def same_anatomy(a, b) -> bool:
    """Array for array, dtype and key order included (``info`` compared as a dict, in order)."""
    x, y = anatomy_to_arrays(a), anatomy_to_arrays(b)
    if list(x) != list(y) or list(a.info.items()) != list(b.info.items()):
        return False
    return all(x[k].dtype == y[k].dtype and np.array_equal(x[k], y[k]) for k in x)


@pytest.fixture(scope="module")
def model():
    return builtin_tongue("coarse")


@pytest.fixture
def folder(tmp_path, monkeypatch):
    (tmp_path / "src").mkdir()
    (tmp_path / "src" / "a.node").write_text("1 0.0 0.0 0.0\n")
    monkeypatch.setenv(icp_cache.ENV, str(tmp_path / "cache"))
    return tmp_path


def counted(model):
    calls = []

    def build():
        calls.append(1)
        return model
    return build, calls


def test_miss_then_hit(folder, model):
    build, calls = counted(model)
    a = icp_cache.cached(folder / "src", ["a.node"], (1000.0, 25.0), build)
    b = icp_cache.cached(folder / "src", ["a.node"], (1000.0, 25.0), build)
    assert len(calls) == 1 and a is model and b is not model and same_anatomy(a, b)
    assert all(v.flags.writeable for v in anatomy_to_arrays(b).values())
    entries = list((folder / "cache").iterdir())
    assert len(entries) == 1 and entries[0].name.startswith("icp-") and entries[0].suffix == ".npz"  # no temp file left


def test_key_follows_files_folder_and_parameters(folder, model):
    d = folder / "src"
    k0 = icp_cache.cache_key(d, ["a.node"], (1000.0, 25.0))
    assert k0 == icp_cache.cache_key(d, ["a.node"], (1000.0, 25.0))
    assert k0 != icp_cache.cache_key(d, ["a.node"], (1000.0, 25.5))
    (d / "a.node").write_text("1 0.0 0.0 0.1\n")
    assert k0 != icp_cache.cache_key(d, ["a.node"], (1000.0, 25.0))
    other = folder / "other"
    other.mkdir()
    (other / "a.node").write_bytes((d / "a.node").read_bytes())
    assert icp_cache.cache_key(other, ["a.node"], (1000.0, 25.0)) != icp_cache.cache_key(d, ["a.node"], (1000.0, 25.0))


@pytest.mark.parametrize("damage", ["flip_payload", "truncate", "magic", "empty", "foreign_key"])
def test_damaged_entry_is_rebuilt(folder, model, damage):
    build, calls = counted(model)
    icp_cache.cached(folder / "src", ["a.node"], (1000.0, 25.0), build)
    (entry,) = list((folder / "cache").iterdir())
    raw = bytearray(entry.read_bytes())
    if damage == "flip_payload":
        raw[len(raw) // 2] ^= 0x40
    elif damage == "truncate":
        raw = raw[: len(raw) // 3]
    elif damage == "magic":
        raw[0] ^= 1
    elif damage == "empty":
        raw = b""
    else:  # a valid entry of another key under this name
        key = icp_cache.cache_key(folder / "src", ["a.node"], (1000.0, 25.0))
        other = folder / "x.npz"
        assert icp_cache.write_entry(other, "f" * 64, model)
        raw = other.read_bytes()
        assert icp_cache.read_entry(other, "f" * 64) is not None and icp_cache.read_entry(other, key) is None
    entry.write_bytes(bytes(raw))
    again = icp_cache.cached(folder / "src", ["a.node"], (1000.0, 25.0), build)
    assert len(calls) == 2 and again is model  # rebuilt ...
    hit = icp_cache.cached(folder / "src", ["a.node"], (1000.0, 25.0), build)
    assert len(calls) == 2 and same_anatomy(hit, model)  # ... and stored again


@pytest.mark.parametrize("value", ["off", "", "0", "None"])
def test_cache_off(folder, model, monkeypatch, value):
    monkeypatch.setenv(icp_cache.ENV, value)
    assert icp_cache.cache_dir() is None
    build, calls = counted(model)
    for _ in range(2):
        assert icp_cache.cached(folder / "src", ["a.node"], (1000.0, 25.0), build) is model
    assert len(calls) == 2 and not (folder / "cache").exists()


def test_default_location_is_the_user_cache(monkeypatch, tmp_path):
    monkeypatch.delenv(icp_cache.ENV, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.setattr(icp_cache.sys, "platform", "linux")
    assert icp_cache.cache_dir() == tmp_path / "tongue_fem"


def test_unwritable_folder_is_ignored(folder, model, monkeypatch):
    (folder / "blocker").write_text("a file where the cache folder would be")
    monkeypatch.setenv(icp_cache.ENV, str(folder / "blocker" / "cache"))
    build, calls = counted(model)
    assert icp_cache.cached(folder / "src", ["a.node"], (1000.0, 25.0), build) is model
    assert icp_cache.cached(folder / "src", ["a.node"], (1000.0, 25.0), build) is model
    assert len(calls) == 2


def test_unreadable_source_file_builds_without_cache(folder, model):
    build, calls = counted(model)
    assert icp_cache.cached(folder / "src", ["missing.node"], (1000.0, 25.0), build) is model
    assert len(calls) == 1 and not (folder / "cache").exists()


# ------------------------------------------------------------------ the ICP model
def test_icp_cached_load_equals_fresh_assembly(icp_dir, tmp_path, monkeypatch):
    monkeypatch.setenv(icp_cache.ENV, str(tmp_path / "cache"))
    d = icp.resolve_icp_dir(icp_dir)
    fresh = icp.assemble_icp(d, icp.read_icp_files(d))
    miss = icp.load_icp(icp_dir)
    assert len(list((tmp_path / "cache").glob("icp-*.npz"))) == 1
    hit = icp.load_icp(icp_dir)
    assert same_anatomy(fresh, miss) and same_anatomy(fresh, hit)
    for name, s in fresh.surfaces.items():
        assert np.array_equal(s.triangles, hit.surfaces[name].triangles)
    assert [len(f) for m in hit.muscles for f in m.fibers] == [len(f) for m in fresh.muscles for f in m.fibers]
    other = icp.load_icp(icp_dir, spring_stiffness=30.0)  # another key: assembled, not the first entry
    assert np.all(other.springs.stiffness == 30.0) and len(list((tmp_path / "cache").glob("icp-*.npz"))) == 2


def test_icp_changed_file_misses(icp_dir, tmp_path, monkeypatch):
    import shutil

    monkeypatch.setenv(icp_cache.ENV, str(tmp_path / "cache"))
    copy = tmp_path / "geometry"
    shutil.copytree(icp_dir, copy, ignore=shutil.ignore_patterns("meshesBadinJawHyoidTongue"))
    a = icp.load_icp(copy)
    (copy / "tongue.node").chmod(0o644)  # the reference files are read-only
    text = (copy / "tongue.node").read_text().splitlines(keepends=True)
    f = text[0].split()
    text[0] = f"{f[0]} {float(f[1]) + 1e-4!r} {f[2]} {f[3]}\n"
    (copy / "tongue.node").write_text("".join(text))
    b = icp.load_icp(copy)
    assert len(list((tmp_path / "cache").glob("icp-*.npz"))) == 2
    assert b.mesh.nodes[0, 0] == pytest.approx(a.mesh.nodes[0, 0] + 1e-4, abs=1e-12)


def test_the_folder_keeps_the_most_recently_used_entries(folder, model, monkeypatch):
    import os
    import time

    monkeypatch.setattr(icp_cache, "KEEP_ENTRIES", 3)
    build, calls = counted(model)
    src = folder / "src"
    for i in range(3):  # three keys (parameters), oldest first
        icp_cache.cached(src, ["a.node"], (1000.0 + i, 25.0), build)
    cache = folder / "cache"
    paths = sorted(cache.glob("icp-*.npz"), key=lambda p: p.stat().st_mtime)
    old = time.time() - 100
    for j, p in enumerate(paths):  # distinct times, whatever the file system's resolution
        os.utime(p, (old + j, old + j))
    first = icp_cache.entry_path(cache, icp_cache.cache_key(src, ["a.node"], (1000.0, 25.0)))
    assert icp_cache.cached(src, ["a.node"], (1000.0, 25.0), build) is not model  # a hit refreshes it
    icp_cache.cached(src, ["a.node"], (2000.0, 25.0), build)  # a fourth key: the least recently used goes
    left = sorted(cache.glob("icp-*.npz"))
    assert len(left) == 3 and first in left and len(calls) == 4
    second = icp_cache.entry_path(cache, icp_cache.cache_key(src, ["a.node"], (1001.0, 25.0)))
    assert second not in left
    assert icp_cache.prune(cache, keep=1) == 2 and len(list(cache.glob("icp-*.npz"))) == 1
