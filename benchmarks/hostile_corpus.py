"""A hostile re-run over every command (issue 23): the inputs a hostile or careless user types.

Complements ``benchmarks/cli_corpus.py`` (the issue's own cases, several of which run
real work) with cheap cases, each refused before any work is done, grouped by kind:

* ``absurd``   -- numbers that parse but are not physics or not a sane size
* ``units``    -- mm typed for m (and m for mm)
* ``types``    -- a word or a fraction where a number or a whole number is wanted
* ``files``    -- missing, empty, binary or directory inputs
* ``loop``     -- a symlink loop as input or output
* ``readonly`` -- an output in a read-only folder (when this script runs as root, whom
  permissions do not stop, the case runs under ``setpriv`` without CAP_DAC_OVERRIDE)
* ``dup``      -- an option given twice: a one-value option keeps the last value
  (docs/cli.md), so a good value followed by a bad one must be refused; a repeatable
  option naming one thing twice (``--set a.b=1 --set a.b=2``) must be refused

Every case runs as its own ``python -m hldesign`` process (address space capped at
6 GiB, wall time capped) and is counted in one category:

* ``traceback``  -- a Python traceback on stderr
* ``internal``   -- exit code 3 or an ``internal error`` line
* ``multi-line`` -- a refusal (exit 2) whose message is not exactly one line
* ``accepted``   -- exit 0 or 1 where a refusal (exit 2) is required
* ``hang``       -- still running at the time cap
* ``signal``     -- ended by a signal
* ``other``      -- any other unexpected exit code
* ``ok``

Usage::

    PYTHONPATH=. python benchmarks/hostile_corpus.py [--only SUBSTRING] [--timeout 60]

Prints one line per case and the counts; exit code 0 when every count but ``ok`` is 0.
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PY = sys.executable
ROOT = Path(__file__).resolve().parents[1]
LOG = ROOT / "tests" / "data" / "rig-logs" / "example_vertical_1.csv"
MEM_CAP = 6 * 1024**3  # address space of each case [bytes]
#: Root without the capabilities that ignore file permissions (the read-only cases).
UNPRIVILEGED = ["setpriv", "--bounding-set=-dac_override,-dac_read_search"]

R = {2}


def _limit():
    resource.setrlimit(resource.RLIMIT_AS, (MEM_CAP, MEM_CAP))


def _fixtures(tmp: Path) -> dict:
    """The command prefixes and the hostile files the cases use, by name."""
    sim = ["simulate", "--set", "guideway.span_count=3", "--speeds", "1000"]
    stu = ["study", "clearance", "--set", "guideway.span_count=3", "--no-figures", "--quiet",
           "--output-dir", str(tmp / "study")]
    tune = ["tune", "--output-dir", str(tmp / "tune")]
    sweep = ["sweep", "--speeds", "1000", "--dry-run"]
    rsim = ["rig", "simulate", "--duration", "2", "--out", str(tmp / "rig.csv")]
    rchk = ["rig", "check", str(LOG)]
    ident = ["identify", str(LOG)]

    binary = tmp / "binary.toml"
    binary.write_bytes(bytes(range(256)) * 8)
    empty = tmp / "empty.csv"
    empty.write_text("")
    binlog = tmp / "binary.csv"
    binlog.write_bytes(b"\x00\xff\xfe" * 500)
    folder = tmp / "a-folder.toml"
    folder.mkdir()
    loop = tmp / "loop-a"
    loop.symlink_to(tmp / "loop-b")
    (tmp / "loop-b").symlink_to(loop)
    ro = tmp / "readonly"
    ro.mkdir()
    ro.chmod(0o555)
    garbage_profile = tmp / "profile.csv"
    garbage_profile.write_text("t,v\n0,abc\n1,2\n")

    return dict(tmp=tmp, sim=sim, stu=stu, tune=tune, sweep=sweep, rsim=rsim, rchk=rchk,
                ident=ident, binary=binary, empty=empty, binlog=binlog, folder=folder,
                loop=loop, ro=ro, garbage_profile=garbage_profile)


def _absurd_cases(add, *, tmp, sim, stu, tune, sweep, rsim, rchk, ident, **_) -> None:
    """The cases of one kind: absurd numbers."""
    # --- absurd numbers ------------------------------------------------------------
    add("absurd", "simulate --speeds 1e308", sim[:3] + ["--speeds", "1e308"])
    add("absurd", "simulate --modes 1000000000", sim + ["--modes", "1000000000"])
    add("absurd", "simulate --transverse-modes -3", sim + ["--transverse-modes", "-3"])
    add("absurd", "simulate gravity 1e6", sim + ["--set", "environment.gravity=1e6"])
    add("absurd", "study --seed 1e20", stu + ["--seed", "100000000000000000000"])
    add("absurd", "study --dt -1", stu + ["--dt", "-1"])
    add("absurd", "linear --position 1e300", ["linear", "--position", "1e300"])
    add("absurd", "linear --speeds inf", ["linear", "--speeds", "inf"])
    add("absurd", "tune --margin 5", tune + ["--margin", "5"])
    add("absurd", "tune --realisations 1000000000", tune + ["--realisations", "1000000000"])
    add("absurd", "tune --speeds -1000", tune + ["--speeds", "-1000"])
    add("absurd", "tune --max-seconds inf", tune + ["--max-seconds", "inf"])
    add("absurd", "sweep --realisations -1", sweep + ["--realisations", "-1"])
    add("absurd", "sweep --distance 1e300", sweep + ["--distance", "1e300"])
    add("absurd", "sweep --dt 1e-30", sweep + ["--dt", "1e-30"])
    add("absurd", "sweep --components 1000000000", sweep + ["--components", "1000000000"])
    add("absurd", "sweep --modes 100", sweep + ["--modes", "100"])
    add("absurd", "sweep --seed -5", sweep + ["--seed", "-5"])
    add("absurd", "sweep --workers 0", sweep + ["--workers", "0"])
    add("absurd", "sweep --speeds 1e9", ["sweep", "--speeds", "1e9", "--dry-run"])
    add("absurd", "rig simulate --duration nan", rsim[:2] + ["--duration", "nan", "--out",
                                                              str(tmp / "n.csv")])
    add("absurd", "rig simulate --irregularity-gain -1", rsim + ["--irregularity-gain", "-1"])
    add("absurd", "rig simulate --seed -1", rsim + ["--seed", "-1"])
    add("absurd", "rig scale --factor inf", ["rig", "scale", "--factor", "inf"])
    add("absurd", "rig check --peak-force 1e300", rchk + ["--peak-force", "1e300"])
    add("absurd", "identify --max-iter 1e12", ident + ["--max-iter", "1000000000000"])
    add("absurd", "--memory-limit 0", ["--memory-limit", "0", "linear"])


def _unit_cases(add, *, sim, tune, sweep, rsim, rchk, **_) -> None:
    """The cases of one kind: units: mm for m, m for mm."""
    # --- units: mm for m, m for mm --------------------------------------------------
    add("units", "simulate clearance 8 (mm for m)",
        sim + ["--set", "magnets.vertical_clearance=8"])
    add("units", "simulate span length 25000 (mm for m)",
        sim + ["--set", "guideway.span_length=25000"])
    add("units", "linear frame spacing 4500 (mm for m)",
        ["linear", "--set", "vehicle.frame_half_spacing=4500"])
    add("units", "tune --lateral-limit 0.002 (m for mm)", tune + ["--lateral-limit", "0.0002"])
    add("units", "tune --vertical-limit 8000 (mm for m)", tune + ["--vertical-limit", "8000"])
    add("units", "sweep --vary span 20000,25000 (mm for m)",
        sweep + ["--vary", "guideway.span_length=20000,25000"])
    add("units", "rig check --stroke 10 (mm for m)", rchk + ["--stroke", "10"])
    add("units", "rig simulate unit offset 900 (mm for m)",
        rsim + ["--set", "unit_offset=900"])


def _type_cases(add, *, tmp, sim, stu, tune, sweep, rsim, ident, **_) -> None:
    """The cases of one kind: wrong types."""
    # --- wrong types ---------------------------------------------------------------
    add("types", "simulate --speeds fast", sim[:3] + ["--speeds", "fast"])
    add("types", "simulate --modes three", sim + ["--modes", "three"])
    add("types", "study --seed 1.5", stu + ["--seed", "1.5"])
    add("types", "linear --position 3m", ["linear", "--position", "3m"])
    add("types", "tune --workers two", tune + ["--workers", "two"])
    add("types", "tune --seed 0.5", tune + ["--seed", "0.5"])
    add("types", "sweep --realisations 2.5", sweep + ["--realisations", "2.5"])
    add("types", "sweep --batch -3", sweep + ["--batch", "-3"])
    add("types", "sweep --set span_count=lots", sweep + ["--set", "guideway.span_count=lots"])
    add("types", "rig simulate --duration 10s", rsim[:2] + ["--duration", "10s", "--out",
                                                             str(tmp / "t.csv")])
    add("types", "rig scale --factor 0,1", ["rig", "scale", "--factor", "0,1"])
    add("types", "identify --fix c_secondary=abc", ident + ["--fix", "c_secondary=abc"])
    add("types", "--memory-limit lots", ["--memory-limit", "lots", "linear"])


def _file_cases(add, *, tmp, sim, tune, sweep, binary, empty, binlog, folder,
                garbage_profile, **_) -> None:
    """The cases of one kind: missing and garbage files."""
    # --- missing and garbage files ------------------------------------------------------
    add("files", "simulate --parameters missing", sim + ["--parameters", str(tmp / "no.toml")])
    add("files", "simulate --parameters binary", sim + ["--parameters", str(binary)])
    add("files", "linear --parameters a folder", ["linear", "--parameters", str(folder)])
    add("files", "simulate --speed-profile garbage CSV",
        sim[:3] + ["--speed-profile", str(garbage_profile)])
    add("files", "simulate --speed-profile missing CSV",
        sim[:3] + ["--speed-profile", str(tmp / "none.csv")])
    add("files", "tune --parameters binary", tune + ["--parameters", str(binary)])
    add("files", "sweep missing sweep file", ["sweep", str(tmp / "none.toml"), "--dry-run"])
    add("files", "sweep binary sweep file", ["sweep", str(binary), "--dry-run"])
    add("files", "rig scale --parameters binary", ["rig", "scale", "--parameters", str(binary)])
    add("files", "rig check empty log", ["rig", "check", str(empty)])
    add("files", "rig check binary log", ["rig", "check", str(binlog)])
    add("files", "rig check a folder", ["rig", "check", str(tmp)])
    add("files", "identify empty log", ["identify", str(empty)])
    add("files", "identify binary log", ["identify", str(binlog)])
    add("files", "identify missing log", ["identify", str(tmp / "none.csv")])


def _loop_cases(add, *, tmp, sim, stu, tune, sweep, rsim, rchk, ident, loop, **_) -> None:
    """The cases of one kind: symlink loops."""
    # --- symlink loops -------------------------------------------------------------------
    add("loop", "simulate --parameters loop", sim + ["--parameters", str(loop)])
    add("loop", "simulate --out loop", sim + ["--out", str(tmp / "loop-a")])
    add("loop", "study --output-dir loop", stu[:-1] + [str(loop)])
    add("loop", "linear --output-dir loop", ["linear", "--output-dir", str(loop)])
    add("loop", "tune --output-dir loop", ["tune", "--output-dir", str(loop)])
    add("loop", "sweep file loop", ["sweep", str(loop), "--dry-run"])
    add("loop", "sweep --store loop", ["sweep", "--speeds", "1000", "--tracks", "none",
                                       "--realisations", "1", "--workers", "1", "--quiet",
                                       "--store", str(loop)])
    add("loop", "identify loop", ["identify", str(loop)])
    add("loop", "identify --json loop", ident + ["--json", str(loop)])
    add("loop", "rig scale --out loop", ["rig", "scale", "--out", str(loop)])
    add("loop", "rig simulate --out loop", rsim[:4] + ["--out", str(loop)])
    add("loop", "rig check --json loop", rchk + ["--json", str(loop)])


def _readonly_cases(add, *, sim, stu, tune, sweep, rsim, rchk, ident, ro, **_) -> None:
    """The cases of one kind: read-only output folder."""
    # --- read-only output folder -----------------------------------------------------
    ro_kw = dict(unprivileged=True)
    add("readonly", "simulate --out read-only", sim + ["--out", str(ro / "r.npz")], **ro_kw)
    add("readonly", "study --output-dir read-only", stu[:-1] + [str(ro / "st")], **ro_kw)
    add("readonly", "linear --output-dir read-only", ["linear", "--output-dir", str(ro)],
        **ro_kw)
    add("readonly", "tune --output-dir read-only", ["tune", "--output-dir", str(ro / "t")],
        **ro_kw)
    add("readonly", "sweep --store read-only",
        ["sweep", "--speeds", "1000", "--tracks", "none", "--realisations", "1", "--workers",
         "1", "--quiet", "--store", str(ro / "s.zarr")], **ro_kw)
    add("readonly", "rig scale --out read-only", ["rig", "scale", "--out", str(ro / "s.toml")],
        **ro_kw)
    add("readonly", "rig simulate --out read-only", rsim[:4] + ["--out", str(ro / "r.csv")],
        **ro_kw)
    add("readonly", "rig check --json read-only", rchk + ["--json", str(ro / "c.json")],
        **ro_kw)
    add("readonly", "identify --json read-only", ident + ["--json", str(ro / "i.json")],
        **ro_kw)
    add("readonly", "identify --plots read-only", ident + ["--plots", str(ro / "p")], **ro_kw)


def _duplicate_cases(add, *, tmp, sim, stu, tune, sweep, rsim, rchk, ident, folder, loop,
                     **_) -> None:
    """The cases of one kind: duplicated options."""
    # --- duplicated options --------------------------------------------------------
    # One value given twice: the last wins (docs/cli.md), and neither may be absurd; the
    # cases give a good value first and a bad one last (each must be refused, cheaply).
    # A repeatable option naming one thing twice is refused (a value would be lost).
    bad_last = [
        ("simulate --seed 1 --seed -1", sim + ["--seed", "1", "--seed", "-1"]),
        ("simulate --speeds 1000 then 1e9", sim + ["--speeds", "1e9"]),
        ("simulate --out a.npz then b.txt", sim + ["--out", str(tmp / "a.npz"), "--out",
                                                   str(tmp / "b.txt")]),
        ("study --output-dir then a loop", stu + ["--output-dir", str(loop)]),
        ("study --irregularity then garbage", stu + ["--irregularity", "fra-3",
                                                     "--irregularity", "fra-9"]),
        ("linear --guideway then garbage", ["linear", "--guideway", "rigid", "--guideway",
                                            "bent"]),
        ("linear --parameters then a missing file",
         ["linear", "--parameters", "kisilowski2020", "--parameters", str(tmp / "no.toml")]),
        ("tune --dt then 1e-9", tune + ["--dt", "5e-4", "--dt", "1e-9"]),
        ("sweep --store then a loop", ["sweep", "--speeds", "1000", "--tracks", "none",
                                       "--realisations", "1", "--workers", "1", "--quiet",
                                       "--store", str(tmp / "a.zarr"), "--store", str(loop)]),
        ("rig simulate --direction then garbage", rsim + ["--direction", "vertical",
                                                          "--direction", "up"]),
        ("rig check --workspace then 5 (m for mm)", rchk + ["--workspace", "0.005",
                                                            "--workspace", "5"]),
        ("identify --json then a folder", ident + ["--json", str(tmp / "a.json"), "--json",
                                                   str(tmp)]),
    ]
    for name, argv in bad_last:
        add("dup", name, argv)
    add("dup", "tune OUTPUT and --output-dir differ", ["tune", str(tmp / "x"), "--output-dir",
                                                       str(tmp / "y")])
    add("dup", "sweep --set same name twice",
        sweep + ["--set", "guideway.span_count=3", "--set", "guideway.span_count=4"])
    add("dup", "simulate --set same name twice",
        sim + ["--set", "guideway.span_count=4"])
    add("dup", "linear --set same name twice",
        ["linear", "--set", "vehicle.carbody_mass=15000", "--set", "vehicle.carbody_mass=1"])
    add("dup", "rig simulate --set same parameter, both spellings",
        rsim + ["--set", "c_secondary=100", "--set", "secondary.vertical_damping=200"])
    add("dup", "identify --fix same name twice",
        ident + ["--fix", "m_carbody=10", "--fix", "m_carbody=11"])
    add("dup", "tune --variables twice", tune + ["--variables", "primary.vertical_stiffness",
                                                 "primary.vertical_stiffness"])
    add("dup", "sweep --vary twice", sweep + ["--vary", "guideway.span_length=20,25",
                                              "--vary", "guideway.span_count=3,4"])
    add("dup", "study --speeds 1000 1000", stu + ["--speeds", "1000", "1000"])

def cases(tmp: Path) -> list[dict]:
    """The corpus: dicts with ``name``, ``kind``, ``argv``, ``want`` (exit codes)."""
    fx = _fixtures(tmp)
    c = []

    def add(kind, name, argv, want=R, **kw):
        c.append(dict(kind=kind, name=name, argv=argv, want=want, **kw))

    _absurd_cases(add, **fx)
    _unit_cases(add, **fx)
    _type_cases(add, **fx)
    _file_cases(add, **fx)
    _loop_cases(add, **fx)
    _readonly_cases(add, **fx)
    _duplicate_cases(add, **fx)
    return c

def classify(case, rc, err, timed_out) -> str:
    """The category of one run (see the module docstring)."""
    if timed_out:
        return "hang"
    if "Traceback" in err:
        return "traceback"
    if rc == 3 or "internal error" in err:
        return "internal"
    if rc is not None and rc < 0:
        return "signal"
    if rc not in case["want"]:
        return "accepted" if case["want"] == R and rc in (0, 1) else "other"
    if rc == 2 and len([ln for ln in err.splitlines() if ln.strip()]) != 1:
        return "multi-line"
    return "ok"


def run_case(case, timeout, env, cwd) -> tuple[str, int | None, str, float]:
    """Run one case; (category, exit code, stderr, seconds)."""
    unpriv = case.get("unprivileged") and os.geteuid() == 0 and shutil.which("setpriv")
    t0 = time.monotonic()
    try:
        p = subprocess.run([*(UNPRIVILEGED if unpriv else []), PY, "-m", "hldesign",
                            *case["argv"]], capture_output=True, text=True, timeout=timeout,
                           env=env, cwd=cwd, preexec_fn=_limit)
        rc, err, to = p.returncode, p.stderr, False
    except subprocess.TimeoutExpired as exc:
        rc, err, to = None, (exc.stderr or b"").decode(errors="replace"), True
    return classify(case, rc, err, to), rc, err, time.monotonic() - t0


def main() -> int:
    """Run the corpus and print the counts; exit code 1 if anything but ``ok`` was counted."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", default="", help="run the cases whose name or kind contains this")
    ap.add_argument("--timeout", type=float, default=60.0, help="wall-time cap per case [s]")
    a = ap.parse_args()
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    env.setdefault("HLDESIGN_MEMORY_LIMIT", "3G")
    counts: dict[str, int] = {}
    by_kind: dict[str, dict[str, int]] = {}
    d = tempfile.mkdtemp(prefix="hldesign-hostile-")
    try:
        tmp = Path(d)
        work = tmp / "cwd"
        work.mkdir()
        t_all = time.monotonic()
        refusals = []   # (seconds, name): a refusal after the work shows as a slow one
        for case in cases(tmp):
            if a.only and a.only not in case["name"] and a.only != case["kind"]:
                continue
            verdict, rc, err, dt = run_case(case, a.timeout, env, work)
            if rc == 2:
                refusals.append((dt, case["name"]))
            counts[verdict] = counts.get(verdict, 0) + 1
            k = by_kind.setdefault(case["kind"], {})
            k[verdict] = k.get(verdict, 0) + 1
            lines = [ln for ln in err.strip().splitlines() if ln.strip()]
            last = (lines[-1] if lines else "")[:160]
            print(f"{verdict:<10} rc={rc!s:<4} {dt:5.1f} s  [{case['kind']}] {case['name']}: "
                  f"{last}", flush=True)
        print(f"{sum(counts.values())} cases in {time.monotonic() - t_all:.0f} s")
        if refusals:
            slow = sorted(refusals, reverse=True)[:3]
            print("slowest refusals (a refusal after the work would top this): "
                  + "; ".join(f"{name} {t:.1f} s" for t, name in slow))
    finally:
        ro = Path(d) / "readonly"
        if ro.exists():
            ro.chmod(0o755)
        shutil.rmtree(d, ignore_errors=True)
    for kind, k in by_kind.items():
        print(f"  {kind:<9} " + ", ".join(f"{v} {n}" for v, n in sorted(k.items())))
    print("counts:", ", ".join(f"{k} {v}" for k, v in sorted(counts.items())))
    return 1 if any(v for k, v in counts.items() if k != "ok") else 0


if __name__ == "__main__":
    signal.signal(signal.SIGINT, signal.default_int_handler)
    sys.exit(main())
