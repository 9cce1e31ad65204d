"""Generated real-time C of the rig controller (issue 21 item 5).

The C is compiled with the system compiler (skipped cleanly without one) and run
by its own harness over a 10 s closed-loop run at 1 kHz of the Python rig model
(sampled skyhook, track and load-cell noise): the bogie states, platform commands
and actuator commands it computes from the logged measurements equal the Python
loop's to 1e-12 of each signal's range.
"""

from __future__ import annotations

import shutil
import subprocess

import numpy as np
import pytest

from hldesign.cli.main import main
from hldesign.model.components.actuator import coil_count
from hldesign.model.rig_loop import tick_function
from hldesign.parameters import load_parameter_set
from hldesign.rig.actuators import build_active_rig
from hldesign.rig.codegen import active_step_function, bogie_step_function, generate
from hldesign.rig.codegen_c import C_FLAGS, C_SOURCES, HARNESS

CC = shutil.which("cc")
needs_cc = pytest.mark.skipif(CC is None, reason="no system C compiler (cc)")
RTOL = 1e-12


def compile_harness(folder, steps):
    """Compile the harness in ``folder`` with the README's flags; the executable's path."""
    srcs = [str(folder / s) for s in C_SOURCES] + [str(folder / f"{s.name}.c") for s in steps]
    exe = folder / HARNESS
    subprocess.run([CC, *C_FLAGS, "-o", str(exe), *srcs, "-lm"], check=True,
                   capture_output=True, text=True)
    return exe


def closed_loop_run(rig, n: int, seed: int = 1):
    """The Python loop over ``n`` ticks: what the controller read and computed each tick."""
    rng = np.random.default_rng(seed)
    zg = np.cumsum(rng.normal(0, 2e-5, (2, n)), axis=1)       # random-walk track [m]
    zg -= np.linspace(0, 1, n) * zg[:, -1:]
    nF = rng.normal(0, 0.02, (2, n))                            # load-cell noise [N]
    acc = tick_function(rig, controller_io=True).mapaccum("run", n, [0], [0])
    x, _, uc, cmd = acc(np.zeros(rig.plant.nx + rig.controller.nx), zg, nF,
                        np.zeros((len(rig.exogenous_inputs), n)), rig.parameter_values)
    return np.asarray(x), np.asarray(uc), np.asarray(cmd)


def _write_csv(path, names, rows):
    lines = [",".join(names)] + [",".join(repr(float(v)) for v in r) for r in rows]
    path.write_text("\n".join(lines) + "\n")


@needs_cc
@pytest.mark.parametrize("direction", ["vertical", "lateral"])
def test_generated_c_equals_the_python_loop_over_10s_at_1khz(tmp_path, direction):
    rig = build_active_rig("krri2021_reduced", direction, "skyhook", sampled=True)
    n = int(round(10.0 / rig.controller_period))
    assert n == 10000
    steps = [bogie_step_function(rig), active_step_function(rig)]
    generate(rig, tmp_path)
    exe = compile_harness(tmp_path, steps)
    x, uc, cmd = closed_loop_run(rig, n)
    ct = rig.controller
    col = {name: uc[i] for i, name in enumerate(ct.input_names)}
    col.update({f"zg_{f}": col[f"irr_{direction}_{f}"] for f in ("front", "rear")})
    col.update({f"f_meas_{f}": col[f"force_measured_{f}"] for f in ("front", "rear")})
    ins = steps[0].inputs[1][1] + steps[0].inputs[2][1] + steps[1].inputs[0][1]
    _write_csv(tmp_path / "in.csv", ins, np.array([col[c] for c in ins]).T)
    subprocess.run([str(exe), str(tmp_path / "in.csv"), str(tmp_path / "out.csv")],
                   check=True, capture_output=True, text=True)
    out = np.genfromtxt(tmp_path / "out.csv", delimiter=",", names=True)
    assert len(out) == n
    nxp = rig.plant.nx
    commands = rig.command_inputs
    expect = {f"{s}_next": x[nxp + i] for i, s in enumerate(ct.state_names)}
    expect.update({f"zb_cmd_{f}": cmd[commands.index(f"platform_command_{f}")]
                   for f in ("front", "rear")})
    for f in ("front", "rear"):
        tag = f"{direction}_{f}"
        force = cmd[commands.index(f"actuator_command_{tag}")]
        expect[f"actuator_command_{tag}"] = force
        # the coil current is the force over the unit's coils: f / (n K)
        K = rig.parameter_values[rig.parameter_names.index("actuator.force_constant")]
        n_coils = coil_count(load_parameter_set("krri2021_reduced"), direction)
        expect[f"current_command_{tag}"] = force / (n_coils * K)
    assert set(expect) == set(out.dtype.names)
    worst = 0.0
    for name, ref in expect.items():
        scale = np.max(np.abs(ref))
        assert scale > 0, name                      # every signal moves in this run
        err = np.max(np.abs(out[name] - ref)) / scale
        worst = max(worst, err)
        assert err <= RTOL, (name, err)
    print(f"{direction}: worst relative difference C - Python {worst:.3g}")


@needs_cc
def test_generated_code_allocates_nothing_and_its_buffers_fit(tmp_path):
    rig = build_active_rig()
    generate(rig, tmp_path)
    for path in tmp_path.glob("*.c"):
        text = path.read_text()
        for word in ("malloc(", "calloc(", "realloc(", "free("):
            assert word not in text, (path.name, word)
    steps = [bogie_step_function(rig), active_step_function(rig)]
    exe = compile_harness(tmp_path, steps)
    r = subprocess.run([str(exe), "--bench", "100"], check=True, capture_output=True, text=True)
    assert "bogie mean_ns" in r.stdout and "active mean_ns" in r.stdout


def test_python_step_is_the_rk4_of_the_bogie_equation():
    """One step against the RK4 of m z'' = F - k (z - zg) written out by hand."""
    rig = build_active_rig()
    step = bogie_step_function(rig)
    m, k = (step.parameter_values[step.parameter_names.index(n)] for n in ("m_bogie",
                                                                             "k_primary"))
    h = rig.controller_period
    x0, zg, F = np.array([1e-3, -2e-3, 0.01, 0.02]), np.array([5e-4, -1e-4]), np.array([3., -1.])

    def f(s):
        z, v = s[:2], s[2:]
        return np.concatenate([v, (F - k * (z - zg)) / m])

    k1 = f(x0)
    k2 = f(x0 + h / 2 * k1)
    k3 = f(x0 + h / 2 * k2)
    k4 = f(x0 + h * k3)
    ref = x0 + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    x1, zb = step(x0, zg, F, step.parameter_values)
    np.testing.assert_allclose(x1, ref, rtol=1e-14, atol=1e-18)
    np.testing.assert_array_equal(zb, x1[:2])


def test_cli_codegen_refuses_an_existing_out_without_force(tmp_path, capsys):
    out = tmp_path / "gen"
    assert main(["rig", "codegen", str(out)]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted(["hl_rig_bogie_step.c", "hl_rig_bogie_step.h",
                            "hl_rig_active_step.c", "hl_rig_active_step.h", "hl_rig.h",
                            "hl_rig.c", "main.c", "Makefile", "README.md"])
    before = (out / "README.md").read_text()
    assert main(["rig", "codegen", str(out), "--direction", "lateral"]) == 2
    assert "use --force" in capsys.readouterr().err
    assert (out / "README.md").read_text() == before         # untouched
    assert main(["rig", "codegen", str(out), "--direction", "lateral", "--force",
                 "--set", "actuator.skyhook_lateral=50", "--set", "m_bogie=8"]) == 0
    text = (out / "README.md").read_text()
    assert "`lateral`" in text and "default 50.0" in text and "default 8.0" in text
    assert not list(tmp_path.glob(".gen.partial-*"))          # staging removed
    assert main(["rig", "codegen", str(tmp_path / "g2"), "--set", "nope=1"]) == 2
    assert "nope" in capsys.readouterr().err
    assert main(["rig", "codegen", str(tmp_path / "g2"), "--set", "actuator.nope=1"]) == 2
    assert "actuator.nope" in capsys.readouterr().err
    # the design set has no groundhook gain: refused in one line, accepted when given
    assert main(["rig", "codegen", str(tmp_path / "g2"), "--law", "groundhook"]) == 2
    assert "actuator.groundhook_vertical" in capsys.readouterr().err
    assert main(["rig", "codegen", str(tmp_path / "g2"), "--law", "groundhook",
                 "--set", "actuator.groundhook_vertical=30"]) == 0
    assert "actuator.groundhook_vertical` (default 30.0)" in (tmp_path / "g2" /
                                                              "README.md").read_text()
