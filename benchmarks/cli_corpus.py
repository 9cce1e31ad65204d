"""Bad-input corpus of issues 13 and 23 for every command (simulate, study, linear, tune, rig,
identify, sweep).

Runs every case as its own ``python -m hldesign`` process (address space capped
with RLIMIT_AS at 6 GiB, ``HLDESIGN_MEMORY_LIMIT`` 3G unless set, wall time capped)
and counts the failure categories of issue 13:

* traceback      -- a Python traceback or an "internal error" line on stderr
* oom            -- killed by a signal, or out of memory (MemoryError caught or not)
* timeout        -- still running at the time cap
* absurd         -- an absurd input accepted (exit 0/1 where exit 2 is required)
* lost           -- exit 0/1 but the promised output file is missing
* multi-line     -- a refusal (exit 2) whose message is not exactly one line
* wrong-code     -- any other unexpected exit code

Usage::

    PYTHONPATH=. python benchmarks/cli_corpus.py [--only SUBSTRING] [--timeout 120]

Prints one line per case and the counts; exit code 0 when every count is zero.
"""

from __future__ import annotations

import argparse
import os
import resource
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PY = sys.executable
#: A rig log the tests vendor (tests/data): the identify and rig cases read it.
LOG = Path(__file__).resolve().parents[1] / "tests" / "data" / "rig-logs" / "example_vertical_1.csv"
MEM_CAP = 6 * 1024**3  # address space of each case [bytes]


def _limit():
    resource.setrlimit(resource.RLIMIT_AS, (MEM_CAP, MEM_CAP))


def cases(tmp: Path) -> list[dict]:
    """(name, argv, expected exit codes, output that must exist on 0/1)."""
    blocker = tmp / "a-file"
    blocker.write_text("x")
    bom = tmp / "bom.toml"
    from hldesign.parameters import load_parameter_set

    good = load_parameter_set("kisilowski2020").to_toml()
    bom.write_bytes(b"\xef\xbb\xbf" + good.encode())
    badtoml = tmp / "bad.toml"
    badtoml.write_text("[vehicle\ncarbody_mass = 1\n")
    huge = tmp / "huge.toml"
    huge.write_text(good.replace("carbody_mass = 15000.0", "carbody_mass = 1e300"))
    newline = tmp / "newline.toml"
    from hldesign.parameters import ParameterSet

    ps = load_parameter_set("kisilowski2020")
    newline.write_text(ParameterSet(name="nl", values=ps.values, assumptions=ps.assumptions,
                                    meta=dict(ps.meta) | {"notes": 'two\nlines "quoted"'},
                                    source="x").to_toml())
    bomlog = tmp / "bom.csv"
    bomlog.write_bytes(b"\xef\xbb\xbf" + LOG.read_bytes())
    badlog = tmp / "bad.csv"
    badlog.write_text("# format: hldesign-rig-log 1\n# direction: sideways\nt,zg1\n0,0\n")
    foreign = tmp / "thesis"
    foreign.mkdir()
    (foreign / "thesis.tex").write_text("\\documentclass{book}\n")
    zerolog = tmp / "zero.csv"
    rows, header = [], False
    for line in LOG.read_text().splitlines():
        if line.startswith("#") or not header:
            header = header or not line.startswith("#")
            rows.append(line)
        else:
            first, *rest = line.split(",")
            rows.append(",".join([first] + ["0"] * len(rest)))
    zerolog.write_text("\n".join(rows) + "\n")
    loop = tmp / "loop-a.csv"
    loop.symlink_to(tmp / "loop-b.csv")
    (tmp / "loop-b.csv").symlink_to(loop)
    sim = ["simulate", "--set", "guideway.span_count=3"]
    stu = ["study", "clearance", "--set", "guideway.span_count=3", "--no-figures", "--quiet"]
    R, OK, V = {2}, {0}, {0, 1}
    return [
        # --- unbounded memory / absurd sizes ------------------------------------------
        dict(name="simulate speed 1e-6 km/h", argv=sim + ["--speeds", "1e-6"], want=R),
        dict(name="simulate speed 0.01 km/h", argv=sim + ["--speeds", "0.01"], want=R),
        dict(name="simulate speed 1 km/h (bounded: refused or runs)",
             argv=["simulate", "--speeds", "1"], want={0, 1, 2}),
        dict(name="simulate --modes 200", argv=sim + ["--speeds", "1000", "--modes", "200"],
             want=R),
        dict(name="study --modes 200", argv=stu + ["--modes", "200"], want=R),
        dict(name="simulate stiffness 1e300",
             argv=sim + ["--speeds", "1000", "--set", "primary.vertical_stiffness=1e300"],
             want=R),
        dict(name="simulate --dt 1e-9", argv=sim + ["--speeds", "1000", "--dt", "1e-9"],
             want=R),
        dict(name="study --speeds 1e-6", argv=stu + ["--speeds", "1e-6"], want=R),
        dict(name="simulate span_count 1e6",
             argv=["simulate", "--speeds", "1000", "--set", "guideway.span_count=1e6"], want=R),
        # --- absurd inputs that used to give numbers with exit 0 ---------------------------
        dict(name="simulate speed 1e9 km/h", argv=sim + ["--speeds", "1e9"], want=R),
        dict(name="linear mass 1e300", argv=["linear", "--set", "vehicle.carbody_mass=1e300"],
             want=R),
        dict(name="linear stiffness 1e300",
             argv=["linear", "--set", "primary.vertical_stiffness=1e300"], want=R),
        dict(name="linear frame mass 1e-300", argv=["linear", "--set",
                                                    "vehicle.frame_mass=1e-300"], want=R),
        dict(name="linear stiffness 0", argv=["linear", "--set",
                                              "secondary.vertical_stiffness=0"], want=R),
        dict(name="linear mass 1e300 in a file", argv=["linear", "--parameters", str(huge)],
             want=R),
        dict(name="simulate --dt 1", argv=sim + ["--speeds", "1000", "--dt", "1"], want=R),
        dict(name="linear --position nan", argv=["linear", "--position", "nan"], want=R),
        dict(name="linear --speeds 0", argv=["linear", "--speeds", "0"], want=R),
        dict(name="linear --speed-kmh -5 (old spelling)", argv=["linear", "--speed-kmh", "-5"],
             want=R),
        # --- output paths checked before the work -----------------------------------------
        dict(name="linear into an uncreatable dir",
             argv=["linear", "--output-dir", str(blocker / "sub")], want=R),
        dict(name="study --output-dir uncreatable",
             argv=stu + ["--output-dir", str(blocker / "sub")], want=R),
        dict(name="study --output-dir is a file", argv=stu + ["--output-dir", str(blocker)],
             want=R),
        dict(name="simulate --out into an uncreatable dir",
             argv=sim + ["--speeds", "1000", "--out", str(blocker / "x.npz")], want=R),
        dict(name="simulate --out existing directory",
             argv=sim + ["--speeds", "1000", "--out", str(tmp)], want=R),
        dict(name="simulate --out .txt", argv=sim + ["--speeds", "1000", "--out",
                                                     str(tmp / "r.txt")], want=R),
        # --- parsing -------------------------------------------------------------------
        dict(name="unknown irregularity", argv=stu + ["--irregularity", "german-medium"],
             want=R),
        dict(name="missing parameter file", argv=stu + ["--parameters", "/no/such.toml"],
             want=R),
        dict(name="parameter file not TOML", argv=["linear", "--parameters", str(badtoml)],
             want=R),
        dict(name="--seed -1", argv=stu + ["--seed", "-1"], want=R),
        dict(name="--seed 1.5", argv=sim + ["--speeds", "1000", "--seed", "1.5"], want=R),
        dict(name="--speeds abc", argv=stu + ["--speeds", "abc"], want=R),
        dict(name="--speeds 1000,1000", argv=stu + ["--speeds", "1000,1000"], want=R),
        dict(name="--set without =", argv=stu + ["--set", "guideway.span_count"], want=R),
        dict(name="--set unknown key", argv=stu + ["--set", "nosuch.key=1"], want=R),
        dict(name="--set nan", argv=["linear", "--set", "vehicle.carbody_mass=nan"], want=R),
        dict(name="--memory-limit 12Q", argv=["--memory-limit", "12Q", "linear"], want=R),
        dict(name="linear --layout bogus", argv=["linear", "--layout", "bogus"], want=R),
        dict(name="linear --modes 0", argv=["linear", "--modes", "0"], want=R),
        dict(name="simulate without a speed", argv=["simulate"], want=R),
        # --- valid inputs that must work ----------------------------------------------
        dict(name="UTF-8 BOM parameter file", argv=["linear", "--parameters", str(bom)],
             want=OK),
        dict(name="parameter file with a newline in a string",
             argv=["linear", "--parameters", str(newline)], want=OK),
        dict(name="linear --speeds 500 1000 into a dir",
             argv=["linear", "--speeds", "500", "1000", "--output-dir", str(tmp / "lin")],
             want=OK, output=tmp / "lin" / "linear.json"),
        dict(name="simulate --out npz", argv=sim + ["--speeds", "1000", "--out",
                                                    str(tmp / "r.npz")],
             want=V, output=tmp / "r.npz"),
        dict(name="study writes its result", argv=stu + ["--output-dir", str(tmp / "st"),
                                                         "--no-fail-on-contact"],
             want=OK, output=tmp / "st" / "summary.json"),
        dict(name="python -m hldesign --version", argv=["--version"], want=OK),
        # --- tune -----------------------------------------------------------------------
        dict(name="tune --dt 1e-9", argv=["tune", "--dt", "1e-9", "--output-dir",
                                           str(tmp / "t1")], want=R),
        dict(name="tune --distance 1e6", argv=["tune", "--distance", "1e6", "--output-dir",
                                                str(tmp / "t2")], want=R),
        dict(name="tune into an uncreatable dir",
             argv=["tune", "--output-dir", str(blocker / "sub")], want=R),
        dict(name="tune --vertical-limit -1", argv=["tune", "--vertical-limit", "-1",
                                                     "--output-dir", str(tmp / "t3")], want=R),
        dict(name="tune --variables nosuch", argv=["tune", "--variables", "nosuch.key",
                                                    "--output-dir", str(tmp / "t4")], want=R),
        dict(name="tune without an output directory", argv=["tune"], want=R),
        # --- rig --------------------------------------------------------------------------
        dict(name="rig scale --factor 1e300", argv=["rig", "scale", "--factor", "1e300",
                                                    "--out", str(tmp / "s.toml")], want=R),
        dict(name="rig scale --factor 0", argv=["rig", "scale", "--factor", "0",
                                                "--out", str(tmp / "s0.toml")], want=R),
        dict(name="rig scale onto its input file",
             argv=["rig", "scale", "--parameters", str(bom), "--out", str(bom)], want=R),
        dict(name="rig simulate --irregularity-gain 1e6",
             argv=["rig", "simulate", "--irregularity-gain", "1e6", "--duration", "2",
                   "--out", str(tmp / "g.csv")], want=R),
        dict(name="rig simulate --duration 1e9",
             argv=["rig", "simulate", "--duration", "1e9", "--out", str(tmp / "d.csv")],
             want=R),
        dict(name="rig simulate writes a log its own check accepts",
             argv=["rig", "simulate", "--duration", "3", "--out", str(tmp / "ok.csv")],
             want=OK, output=tmp / "ok.csv"),
        dict(name="rig check --carbody-mass 0",
             argv=["rig", "check", str(LOG), "--carbody-mass", "0"], want=R),
        dict(name="rig check missing log", argv=["rig", "check", str(tmp / "none.csv")],
             want=R),
        # --- identify ---------------------------------------------------------------------
        dict(name="identify a UTF-8 BOM log", argv=["identify", str(bomlog), "--no-split-half"],
             want=V),
        dict(name="identify --json DIR", argv=["identify", str(LOG), "--json", str(tmp)],
             want=R),
        dict(name="identify --plots onto an existing file",
             argv=["identify", str(LOG), "--plots", str(blocker)], want=R),
        dict(name="identify malformed log", argv=["identify", str(badlog)], want=R),
        dict(name="identify --free nosuch", argv=["identify", str(LOG), "--free", "nosuch"],
             want=R),
        dict(name="identify --max-iter 0", argv=["identify", str(LOG), "--max-iter", "0"],
             want=R),
        dict(name="identify writes its JSON",
             argv=["identify", str(LOG), "--no-split-half", "--json", str(tmp / "id.json")],
             want=V, output=tmp / "id.json"),
        # --- sweep ------------------------------------------------------------------------
        dict(name="sweep bad sweep file", argv=["sweep", str(badtoml)], want=R),
        dict(name="sweep unknown track",
             argv=["sweep", "--speeds", "1000", "--tracks", "fra-9", "--dry-run"], want=R),
        dict(name="sweep unreachable scheduler",
             argv=["sweep", "--speeds", "1000", "--realisations", "1", "--scheduler",
                   "tcp://127.0.0.1:9", "--store", str(tmp / "sw.zarr"), "--quiet"], want=R),
        dict(name="sweep --realisations 1e9 (budget)",
             argv=["sweep", "--speeds", "1000", "--realisations", "1000000000", "--dry-run"],
             want=R),
        # --- issue 23: absurd inputs at every entry point, data never lost -------------
        dict(name="sweep --force onto a foreign folder",
             argv=["sweep", "--speeds", "1000", "--tracks", "none", "--realisations", "1",
                   "--workers", "1", "--store", str(foreign), "--force", "--quiet"], want=R),
        dict(name="tune --vertical-limit 8000 (mm for m)",
             argv=["tune", "--vertical-limit", "8000", "--output-dir", str(tmp / "t5")], want=R),
        dict(name="tune --vertical-limit 1e300",
             argv=["tune", "--vertical-limit", "1e300", "--output-dir", str(tmp / "t6")], want=R),
        dict(name="tune --probability 1e-300",
             argv=["tune", "--probability", "1e-300", "--output-dir", str(tmp / "t7")], want=R),
        dict(name="tune --workers 100000",
             argv=["tune", "--workers", "100000", "--output-dir", str(tmp / "t8")], want=R),
        dict(name="tune duplicated --variables",
             argv=["tune", "--variables", "primary.vertical_stiffness",
                   "primary.vertical_stiffness", "--output-dir", str(tmp / "t9")], want=R),
        dict(name="tune --verify-realisations 0",
             argv=["tune", "--verify", "--verify-realisations", "0", "--output-dir",
                   str(tmp / "t10")], want=R),
        dict(name="tune --seed with 171 digits",
             argv=["tune", "--seed", "1" + "0" * 170, "--output-dir", str(tmp / "t11")],
             want=R),
        dict(name="sweep two --vary", argv=["sweep", "--speeds", "1000", "--vary",
                                             "guideway.span_length=20,25", "--vary",
                                             "primary.vertical_damping=1,2", "--dry-run"],
             want=R),
        dict(name="sweep --realisations with 171 digits",
             argv=["sweep", "--speeds", "1000", "--realisations", "1" + "0" * 170,
                   "--dry-run"], want=R),
        dict(name="sweep --scheduler notaurl",
             argv=["sweep", "--speeds", "1000", "--scheduler", "notaurl", "--store",
                   str(tmp / "sw2.zarr")], want=R),
        dict(name="simulate frame outside a 25 m body",
             argv=sim + ["--speeds", "1000", "--set", "vehicle.frame_half_spacing=100"],
             want=R),
        dict(name="simulate secondary stiffness 1e-6",
             argv=sim + ["--speeds", "1000", "--set", "secondary.vertical_stiffness=1e-6"],
             want=R),
        dict(name="rig check --workspace 5 (m for mm)",
             argv=["rig", "check", str(LOG), "--workspace", "5"], want=R),
        dict(name="rig simulate --duration 0.0005",
             argv=["rig", "simulate", "--duration", "0.0005", "--out", str(tmp / "s.csv")],
             want=R),
        dict(name="identify an all-zero log", argv=["identify", str(zerolog)], want=R),
        dict(name="rig check a symlink loop", argv=["rig", "check", str(loop)], want=R),
        # --- the memory budget is applied (needs simulate()'s own check, `simcore`) ---
        dict(name="study --memory-limit 1M", argv=["--memory-limit", "1M"] + stu
             + ["--output-dir", str(tmp / "m")], want=R, needs="simcore budget check"),
    ]


def classify(case, rc, err, elapsed, timed_out) -> str:
    if timed_out:
        return "timeout"
    if "Traceback" in err or "internal error" in err:
        return "traceback"
    if rc is not None and rc < 0:
        return "oom" if rc == -signal.SIGKILL else f"signal {-rc}"
    if "MemoryError" in err or "out of memory" in err:
        return "oom"
    if rc not in case["want"]:
        if case["want"] == {2} and rc in (0, 1):
            return "absurd"
        return "wrong-code"
    if rc == 2 and len([ln for ln in err.splitlines() if ln.strip()]) != 1:
        return "multi-line"
    if rc in (0, 1) and case.get("output") and not Path(case["output"]).exists():
        return "lost"
    return "ok"


def run_case(case, timeout, env) -> tuple[str, int | None, str, float]:
    t0 = time.monotonic()
    try:
        p = subprocess.run([PY, "-m", "hldesign", *case["argv"]], capture_output=True,
                           text=True, timeout=timeout, env=env, preexec_fn=_limit)
        rc, err, to = p.returncode, p.stderr, False
    except subprocess.TimeoutExpired as exc:
        rc, err, to = None, (exc.stderr or b"").decode(errors="replace"), True
    dt = time.monotonic() - t0
    return classify(case, rc, err, dt, to), rc, err, dt


def interrupt_case(tmp: Path, env) -> tuple[str, str]:
    """SIGTERM during a study's first crossing: exit 130 within seconds, nothing at the
    destination, the staging directory marked INCOMPLETE, and the next run says so."""
    out = tmp / "intr"
    argv = [PY, "-m", "hldesign", "study", "clearance", "--output-dir", str(out),
            "--no-fail-on-contact"]
    p = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         env=env)
    first = p.stderr.readline()  # "[1/2] 1000 km/h: crossing simulated ..." (inside the run)
    p.send_signal(signal.SIGTERM)
    t0 = time.monotonic()
    try:
        _, err = p.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        p.kill()
        return "timeout", "did not stop within 30 s of SIGTERM"
    stop = time.monotonic() - t0
    if p.returncode in (0, 1):
        return "ok (finished before the signal)", f"rc {p.returncode}"
    if p.returncode != 130 or "interrupted" not in err:
        return "wrong-code", f"rc {p.returncode}: {err.strip()[-200:]}"
    if (out / "summary.json").exists():
        return "lost", "an interrupted run left something that looks like a result"
    partial = [d for d in tmp.glob(".intr.partial-*") if (d / "INCOMPLETE").exists()]
    if not partial:
        return "wrong-code", f"no INCOMPLETE staging directory after {first.strip()!r}"
    again = subprocess.run(argv, capture_output=True, text=True, env=env)
    if again.returncode != 2 or "interrupted run left" not in again.stderr:
        return "wrong-code", f"rerun: rc {again.returncode}: {again.stderr.strip()}"
    return "ok", (f"exit 130 {stop:.1f} s after SIGTERM; rerun: "
                  f"{again.stderr.strip()[:120]}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", default="", help="run the cases whose name contains this")
    ap.add_argument("--timeout", type=float, default=120.0, help="wall-time cap per case [s]")
    ap.add_argument("--no-interrupt", action="store_true", help="skip the SIGTERM case")
    a = ap.parse_args()
    env = dict(os.environ)
    # the budget each command is given: below the address-space cap of the cases, so that a
    # case that respects the budget can never be killed by the cap
    env.setdefault("HLDESIGN_MEMORY_LIMIT", "3G")
    counts: dict[str, int] = {}
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        for case in cases(tmp):
            if a.only not in case["name"]:
                continue
            verdict, rc, err, dt = run_case(case, a.timeout, env)
            counts[verdict] = counts.get(verdict, 0) + 1
            last = (err.strip().splitlines() or [""])[-1][:150]
            note = f"  [needs {case['needs']}]" if case.get("needs") and verdict != "ok" else ""
            print(f"{verdict:<10} rc={rc!s:<4} {dt:6.1f} s  {case['name']}: {last}{note}",
                  flush=True)
        if not a.no_interrupt and not a.only:
            verdict, detail = interrupt_case(tmp, env)
            key = verdict.split()[0]
            counts[key] = counts.get(key, 0) + 1
            print(f"{verdict:<10} SIGTERM during study: {detail}", flush=True)
    print("counts:", ", ".join(f"{k} {v}" for k, v in sorted(counts.items())))
    bad = sum(v for k, v in counts.items() if k != "ok")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
