"""The shared compiled-code cache under concurrency (issue 11, item 1).

Several processes that ask for the same library at once must all get a
working library, and the compiler must run exactly once; a broken library in
the cache is rebuilt, not loaded; compiler failures are one-line HLDesignErrors.
"""

from __future__ import annotations

import ctypes
import multiprocessing as mp
import os
import stat
import sys
from pathlib import Path

import pytest

from hldesign.errors import HLDesignError, SolverError
from hldesign.simulation import ccache, compiled

pytestmark = pytest.mark.skipif(ccache.have_compiler() is None, reason="no C compiler")

SOURCE = """
double hl_probe(double x) { return 3.0 * x + 1.0; }
double hl_other(double x) { return x * x; }
"""


def _counting_compiler(tmp_path: Path, delay: float = 0.5) -> tuple[Path, Path]:
    """A ``cc`` wrapper that logs each compile and sleeps (widens any race window)."""
    real = ccache.have_compiler()
    log = tmp_path / "compiles.log"
    cc = tmp_path / "cc-wrapper"
    cc.write_text("#!/bin/sh\n"
                  f'case "$1" in --version) exec "{real}" --version;; esac\n'
                  f'echo "$$" >> "{log}"\nsleep {delay:g}\nexec "{real}" "$@"\n')
    cc.chmod(cc.stat().st_mode | stat.S_IXUSR)
    return cc, log


def _worker(args):
    """In a fresh (spawned) process: compile-or-load, then call the symbol."""
    cache, cc, barrier = args
    os.environ["HLDESIGN_CACHE"] = cache
    barrier.wait(timeout=60)
    lib = ccache.compile_cached(SOURCE, "hltest", cc=cc, symbols=("hl_probe", "hl_other"))
    f = ctypes.CDLL(str(lib)).hl_probe
    f.restype, f.argtypes = ctypes.c_double, [ctypes.c_double]
    return str(lib), f(2.0)


def test_processes_on_an_empty_cache_all_succeed_with_one_compile(tmp_path):
    cache = tmp_path / "cache"
    cc, log = _counting_compiler(tmp_path)
    ctx = mp.get_context("spawn")
    n = 4
    with ctx.Manager() as manager:
        barrier = manager.Barrier(n)
        with ctx.Pool(n) as pool:
            out = pool.map(_worker, [(str(cache), str(cc), barrier)] * n)
    assert [v for _, v in out] == [7.0] * n
    assert len({p for p, _ in out}) == 1
    assert len(log.read_text().split()) == 1          # the compiler ran once
    # nothing temporary is left behind: the library, its source and the lock file
    names = sorted(p.suffix for p in cache.iterdir())
    assert names == [".c", ".lock", ".so", ".sum"], names


def _has_symbol_in_fresh_process(lib: Path, name: str) -> bool:
    import subprocess

    code = f"import ctypes; print(hasattr(ctypes.CDLL({str(lib)!r}), {name!r}))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    return out.stdout.strip() == "True"


def test_a_broken_cached_library_is_rebuilt(tmp_path, monkeypatch):
    monkeypatch.setenv("HLDESIGN_CACHE", str(tmp_path / "cache"))
    cc, log = _counting_compiler(tmp_path, delay=0)
    lib = ccache.compile_cached(SOURCE, "hltest", cc=str(cc), symbols=("hl_probe",))
    other = ccache.compile_cached("double hl_zzz(double x) { return x; }", "hlx", cc=str(cc))
    # a library without the symbol under the cache name (what racing writers produced)
    bad = lib.with_name("bad.so")
    bad.write_bytes(other.read_bytes())
    os.replace(bad, lib)
    assert not _has_symbol_in_fresh_process(lib, "hl_probe")
    again = ccache.compile_cached(SOURCE, "hltest", cc=str(cc), symbols=("hl_probe",))
    assert again == lib and len(log.read_text().split()) == 3
    assert _has_symbol_in_fresh_process(lib, "hl_probe")
    # garbage is rebuilt too
    bad.write_bytes(b"not a library")
    os.replace(bad, lib)
    ccache.compile_cached(SOURCE, "hltest", cc=str(cc), symbols=("hl_probe",))
    assert len(log.read_text().split()) == 4
    assert _has_symbol_in_fresh_process(lib, "hl_probe")


def test_the_key_depends_on_compiler_version_and_flags(tmp_path, monkeypatch):
    cc = ccache.have_compiler()
    k = ccache.cache_key(SOURCE, cc)
    assert k == ccache.cache_key(SOURCE, cc)
    assert k != ccache.cache_key(SOURCE, cc, flags=("-O3",))
    assert k != ccache.cache_key(SOURCE + " ", cc)
    # the same compiler path after an upgrade: a new key (an old library is not reused)
    fake = tmp_path / "cc"

    def version(v):
        fake.write_text(f'#!/bin/sh\ncase "$1" in --version) echo "fakecc {v}";; '
                        f'*) exec "{cc}" "$@";; esac\n')
        fake.chmod(0o755)
        ccache._compiler_version.cache_clear()
        return ccache.cache_key(SOURCE, str(fake))

    k1, k2 = version("12.2"), version("13.1")
    assert k1 != k2 and version("12.2") == k1
    assert ccache._compiler_version(str(fake)) == "fakecc 12.2"
    # and another machine type
    monkeypatch.setattr(ccache.platform, "machine", lambda: "riscv64")
    assert version("12.2") != k1


def test_compiler_failures_are_one_line_errors(tmp_path, monkeypatch):
    monkeypatch.setenv("HLDESIGN_CACHE", str(tmp_path))
    with pytest.raises(ccache.CompileError) as err:
        ccache.compile_cached("this is not C;", "hlbad", symbols=("x",))
    assert isinstance(err.value, SolverError) and isinstance(err.value, HLDesignError)
    assert "\n" not in str(err.value) and "hlbad_" in str(err.value)
    with pytest.raises(ccache.CompileError, match="lacks symbol"):
        ccache.compile_cached(SOURCE, "hlsym", symbols=("hl_missing",))
    # nothing half-written is published
    assert not list(tmp_path.glob("*.so"))
    monkeypatch.setattr(ccache, "have_compiler", lambda: None)
    with pytest.raises(ccache.CompileError, match="no C compiler"):
        ccache.compile_cached(SOURCE, "hltest")


def test_simulator_falls_back_to_the_virtual_machine_when_the_build_fails(tmp_path,
                                                                          monkeypatch):
    import casadi as ca
    import numpy as np

    monkeypatch.setenv("HLDESIGN_CACHE", str(tmp_path))
    x, u, p = ca.SX.sym("x", 2), ca.SX.sym("u", 1), ca.SX.sym("p", 1)
    step = ca.Function("st", [x, u, p], [ca.vertcat(x[1], -p * x[0] + u), ca.SX.zeros(1)])
    out = ca.Function("ou", [x, u, p], [x[0] + u])
    ok = compiled.Simulator(step, out)
    assert ok.backend == "compiled-c"
    broken = tmp_path / "broken-cc"
    broken.write_text("#!/bin/sh\necho 'broken: internal error' >&2\nexit 1\n")
    broken.chmod(0o755)
    monkeypatch.setenv("CC", str(broken))
    monkeypatch.setattr(compiled, "cache_key", lambda *a, **k: "fresh")
    with pytest.warns(UserWarning, match="broken: internal error"):
        vm = compiled.Simulator(step, out, compile=True)
    assert vm.backend == "casadi-vm"
    U = np.linspace(0, 1, 7).reshape(1, -1)
    Xa, _ = ok.run(np.array([1.0, 0.0]), U, np.array([0.5]))
    Xb, _ = vm.run(np.array([1.0, 0.0]), U, np.array([0.5]))
    np.testing.assert_allclose(Xa, Xb, rtol=1e-14, atol=0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(pytest.main([__file__, "-q"]))
