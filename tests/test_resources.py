"""The memory budget reads the machine through psutil; sizes are powers of 1024."""

from __future__ import annotations

from types import SimpleNamespace

import psutil
import pytest

from hldesign import resources
from hldesign.errors import ParameterError, ResourceLimitError


@pytest.fixture
def no_limit(monkeypatch):
    monkeypatch.setattr(resources, "_override", None)
    monkeypatch.delenv("HLDESIGN_MEMORY_LIMIT", raising=False)


def test_default_limit_is_half_of_what_psutil_reports_available(no_limit, monkeypatch):
    monkeypatch.setattr(psutil, "virtual_memory",
                        lambda: SimpleNamespace(available=10 * 1024**3, total=16 * 1024**3))
    assert resources.memory_limit_bytes() == 5 * 1024**3
    # a small machine still gets the 256 MiB floor
    monkeypatch.setattr(psutil, "virtual_memory", lambda: SimpleNamespace(available=1024**2))
    assert resources.memory_limit_bytes() == 256 * 1024**2


def test_unreadable_memory_figure_assumes_4_gib(no_limit, monkeypatch):
    def fail():
        raise OSError("no /proc")

    monkeypatch.setattr(psutil, "virtual_memory", fail)
    assert resources.memory_limit_bytes() == 2 * 1024**3


def test_real_machine_figure_is_psutils(no_limit):
    # the two reads are a moment apart: allow what other processes allocate meanwhile
    assert resources._available_bytes() == pytest.approx(
        psutil.virtual_memory().available, rel=0.05)


@pytest.mark.parametrize("text, value", [("8G", 8 * 1024**3), ("8GiB", 8 * 1024**3),
                                         ("512M", 512 * 1024**2), ("1e9", 10**9),
                                         (" 2 k ", 2048), (4096, 4096)])
def test_sizes_are_powers_of_1024(text, value):
    assert resources.parse_bytes(text) == value


@pytest.mark.parametrize("text", ["lots", "-1G", "0", "1e30"])
def test_bad_sizes_name_the_field(text):
    with pytest.raises(ParameterError, match=r"^--memory-limit = "):
        resources.parse_bytes(text, "--memory-limit")


def test_refusal_names_estimate_limit_and_knob(monkeypatch):
    monkeypatch.setattr(resources, "_override", 1024**3)
    with pytest.raises(ResourceLimitError) as exc:
        resources.check_memory(3 * 1024**3, "a big job", "use less")
    msg = str(exc.value)
    assert "a big job needs ~3.0 GiB" in msg and "memory limit 1.0 GiB" in msg
    assert "use less" in msg
