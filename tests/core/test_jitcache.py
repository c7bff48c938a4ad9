"""The kernels' cache is dropped when a kernel source changes (numba alone would keep a kernel
whose helper in another file changed)."""

from navsvc import jitcache


def _package(tmp_path):
    for name in jitcache.SOURCES:
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text(f"# {name}\n")
    for folder in (tmp_path / "__pycache__", tmp_path / "io" / "__pycache__"):
        folder.mkdir(exist_ok=True)
    return tmp_path


def _cached(pkg):
    for name in ("strapdown._step-60.py311.nbi", "strapdown._step-60.py311.1.nbc", "other.cpython-311.pyc"):
        (pkg / "__pycache__" / name).write_bytes(b"x")
    (pkg / "io" / "__pycache__" / "timeline.take-100.py311.nbi").write_bytes(b"x")


def test_a_changed_helper_drops_every_cached_kernel_and_an_unchanged_one_keeps_them(tmp_path):
    # GIVEN a package with cached kernels and no stamp yet (a checkout from before stamps)
    pkg = _package(tmp_path)
    _cached(pkg)
    # WHEN it is refreshed, THEN the kernels go (not the bytecode) and the stamp is written
    assert jitcache.refresh(pkg)
    assert sorted(p.name for p in (pkg / "__pycache__").iterdir()) == ["kernel-sources.sha1", "other.cpython-311.pyc"]
    assert not any((pkg / "io" / "__pycache__").iterdir())
    # AND with the sources as they were, a new cache is kept
    _cached(pkg)
    assert not jitcache.refresh(pkg)
    assert (pkg / "__pycache__" / "strapdown._step-60.py311.nbi").exists()
    # AND after earth.py changes (strapdown.py untouched), the strapdown's kernel goes too
    (pkg / "earth.py").write_text("# the Earth as a sphere\n")
    assert jitcache.refresh(pkg)
    assert not (pkg / "__pycache__" / "strapdown._step-60.py311.nbi").exists()


def test_a_package_that_cannot_be_written_is_left_alone(tmp_path):
    pkg = _package(tmp_path)
    (pkg / "__pycache__").rmdir()
    (pkg / "__pycache__").write_text("not a folder")  # the stamp cannot be written
    assert jitcache.refresh(pkg) is False


def test_every_module_with_a_kernel_is_stamped():
    # a kernel module left out of SOURCES would bring back the stale-cache fault for its callers
    with_kernels = {str(p.relative_to(jitcache.PACKAGE)) for p in jitcache.PACKAGE.rglob("*.py")
                    if "njit" in p.read_text() and p.name != "jitcache.py"}
    assert with_kernels <= set(jitcache.SOURCES)
