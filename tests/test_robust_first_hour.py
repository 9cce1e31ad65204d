"""The first hour (issue 23, item 4): fast start, progress on long phases, common options."""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from _shared import parser_leaves

from hldesign.cli.main import COMMAND_HELP, build_parser

ROOT = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, PYTHONPATH=str(ROOT))


def _cpu_seconds(args) -> float:
    """CPU time (user + system) of ``python args`` in a fresh process [s]."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    subprocess.run([sys.executable, *args], cwd=ROOT, env=ENV, check=True,
                   capture_output=True, timeout=120)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


@pytest.mark.parametrize("flag", ["--version", "--help"])
def test_version_and_help_cost_under_0_3_s_of_cpu(flag):
    assert min(_cpu_seconds(["-m", "hldesign", flag]) for _ in range(2)) < 0.3


@pytest.mark.parametrize("command", sorted(COMMAND_HELP))
def test_every_commands_help_costs_under_1_s_of_cpu(command):
    # tune --help cost 1.5 s (hldesign.design imports scipy.signal for its constants)
    assert min(_cpu_seconds(["-m", "hldesign", command, "--help"]) for _ in range(2)) < 1.0


def test_tunes_constraint_choices_are_the_libraries():
    from hldesign.cli.tune import CONSTRAINTS as cli
    from hldesign.design.problem import CONSTRAINTS

    assert tuple(cli) == tuple(CONSTRAINTS)


def test_simulation_import_and_versions_stay_light():
    code = ("import sys, hldesign.simulation as s; v = s.versions(); "
            "print('scipy.interpolate' in sys.modules, 'control' in sys.modules, "
            "v['control'] is not None, v['scipy'] is not None)")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=ENV, text=True,
                         capture_output=True, check=True, timeout=120).stdout.split()
    assert out == ["False", "False", "True", "True"]


def test_top_level_help_lists_every_command_with_its_own_help():
    full = build_parser()
    sub = next(a for a in full._actions if isinstance(a, argparse._SubParsersAction))
    registered = {c.dest: c.help for c in sub._choices_actions}
    assert registered == COMMAND_HELP


def test_quiet_and_verbose_on_every_command():
    leaves = list(parser_leaves(build_parser()))
    assert len(leaves) >= 9
    for leaf in leaves:
        options = {o for a in leaf._actions for o in a.option_strings}
        assert {"--quiet", "--verbose", "--memory-limit"} <= options, leaf.prog


def test_quiet_with_verbose_is_refused(capsys):
    from hldesign.cli.main import main

    assert main(["linear", "--quiet", "--verbose"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--quiet and --verbose" in err[0]


def test_ipopt_iterations_are_reported_with_objective_and_violation():
    from hldesign.design.progress import IterationProgress

    lines = []
    x = ca.MX.sym("x", 2)
    cb = IterationProgress(lines.append, 2, 1, [1.0], [np.inf], scale=10.0, label="round 1")
    solver = ca.nlpsol("s", "ipopt", {"x": x, "f": ca.sumsqr(x), "g": x[0] + x[1]},
                       {"iteration_callback": cb, "ipopt.print_level": 0, "print_time": False,
                        "ipopt.sb": "yes"})
    sol = solver(x0=[3.0, -3.0], lbg=1.0, ubg=np.inf)
    assert float(sol["f"]) == pytest.approx(0.5, rel=1e-6)
    assert lines and lines[0].startswith("  round 1: IPOPT iteration 1: objective 180")
    assert "constraint violation 1" in lines[0]   # x0 + x1 = 0 < 1


def test_crossings_eta_is_throttled_and_ends_with_the_total():
    from hldesign.design.progress import crossings_eta

    lines = []
    p = crossings_eta(lines.append, "verify 1000 km/h", min_interval=3600.0)
    for done in range(1, 101):
        p(done, 100)
    assert len(lines) == 2   # the first and the last
    assert lines[-1].startswith("  verify 1000 km/h: 100/100 crossings") and "ETA 0 s" in lines[-1]
    assert crossings_eta(None, "x") is None
