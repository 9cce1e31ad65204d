"""``hldesign identify`` command line: outputs checked before the solve, interrupts, exit codes."""

import pytest
from _shared import LOGS

from hldesign.cli.main import main

LOG = str(LOGS / "example_vertical_1.csv")


def test_json_onto_a_directory_is_refused_before_the_fit(tmp_path, capsys):
    assert main(["identify", LOG, "--json", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "is a directory" in err and "Traceback" not in err


def test_existing_plot_file_is_refused_before_the_fit(tmp_path, capsys, monkeypatch):
    import hldesign.identification.identify as ident

    def boom(*a, **k):  # the fit must not even start
        raise AssertionError("identify ran although an output would be refused")

    monkeypatch.setattr(ident, "identify", boom)
    (tmp_path / "example_vertical_1_fit.png").write_bytes(b"keep")
    assert main(["identify", LOG, "--plots", str(tmp_path)]) == 2
    assert "exists" in capsys.readouterr().err
    assert (tmp_path / "example_vertical_1_fit.png").read_bytes() == b"keep"


def test_bad_max_iter_and_solver_combination(capsys):
    assert main(["identify", LOG, "--max-iter", "0"]) == 2
    assert main(["identify", LOG, "--model", "carbody", "--solver", "ipopt"]) == 2
    err = capsys.readouterr().err
    assert "--max-iter" in err and "--model loop" in err


def test_free_help_lists_the_valid_names(capsys):
    with pytest.raises(SystemExit):
        main(["identify", "--help"])
    out = capsys.readouterr().out
    for n in ("c_secondary", "k_secondary", "loadcell_gain", "m_carbody",
              "friction_secondary", "k_primary"):
        assert n in out


def test_interrupt_during_the_fit_exits_130_and_writes_nothing(tmp_path, capsys, monkeypatch):
    import hldesign.identification.lm as lm
    import hldesign.identification.loop_fit as loop_fit

    def interrupted():
        raise KeyboardInterrupt

    monkeypatch.setattr(lm, "check_interrupt", interrupted)  # car-body fit (shared LM)
    monkeypatch.setattr(loop_fit, "check_interrupt", interrupted)  # loop stage of --model auto
    out = tmp_path / "fit.json"
    assert main(["identify", LOG, "--json", str(out)]) == 130
    assert "interrupted" in capsys.readouterr().err
    assert not out.exists()


def test_cli_pins_blas_to_one_thread_unless_told_otherwise():
    """The CLI sets one BLAS thread before numpy loads (small matrices only contend for
    threads: the prediction-error fit of a 10 s log took 19.5 s instead of 6.6 s on a
    busy machine); a user's own setting is kept."""
    import os
    import subprocess
    import sys

    code = ("import hldesign.cli.main, os, sys; "
            "print('numpy' in sys.modules, os.environ['OPENBLAS_NUM_THREADS'])")
    env = {k: v for k, v in os.environ.items()
           if k not in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, check=True).stdout.split()
    assert out == ["False", "1"]
    env["OPENBLAS_NUM_THREADS"] = "3"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, check=True).stdout.split()
    assert out == ["False", "3"]
