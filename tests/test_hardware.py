"""The training precision follows what the CPU runs natively."""

from __future__ import annotations

from pathlib import Path

import pytest

from semantic_exploration import hardware


@pytest.mark.parametrize(
    ("flags", "env", "expected"),
    [
        ({"avx2", "fma"}, {}, "float32"),
        ({"avx2", "avx512f", "avx512bw"}, {}, "float32"),
        ({"avx2", "avx512f", "avx512_bf16"}, {}, "bfloat16"),
        ({"avx2", "avx512f", "amx_bf16", "amx_tile"}, {}, "bfloat16"),
        ({"avx2", "avx512f", "amx_bf16", "amx_tile"}, {"ONEDNN_MAX_CPU_ISA": "AVX2"}, "float32"),
        ({"avx2", "avx512f", "amx_bf16", "amx_tile"}, {"ATEN_CPU_CAPABILITY": "avx2"}, "float32"),
    ],
)
def test_auto_precision_by_cpu(monkeypatch: pytest.MonkeyPatch, flags: set[str], env: dict[str, str],
                               expected: str) -> None:
    monkeypatch.setattr(hardware, "cpu_flags", lambda: frozenset(flags))
    monkeypatch.delenv("ONEDNN_MAX_CPU_ISA", raising=False)
    monkeypatch.delenv("ATEN_CPU_CAPABILITY", raising=False)
    for key, value in env.items():
        monkeypatch.setenv(key, value)
    assert hardware.resolve_precision("auto") == expected


def test_explicit_precision_is_kept() -> None:
    assert hardware.resolve_precision("bfloat16") == "bfloat16"
    assert hardware.resolve_precision("float32") == "float32"


def test_capability_names_the_machine() -> None:
    facts = hardware.capability()
    for key in ("cpu", "avx2", "avx512", "amx", "torch", "torch_threads", "auto_precision"):
        assert key in facts
    assert facts["auto_precision"] in ("float32", "bfloat16")


def test_steal_fraction_is_the_share_of_cpu_time_taken_meanwhile(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    stat = tmp_path / "stat"
    # user nice system idle iowait irq softirq steal guest guest_nice
    stat.write_text("cpu  100 0 50 800 0 0 0 50 7 0\ncpu0 50 0 25 400 0 0 0 25 3 0\n")
    assert hardware.cpu_time_split(str(stat)) == (50, 1000)
    assert hardware.cpu_time_split(str(tmp_path / "missing")) is None
    stat.write_text("intr 1 2 3\n")
    assert hardware.cpu_time_split(str(stat)) is None
    monkeypatch.setattr(hardware, "cpu_time_split", lambda: (150, 1400))
    assert hardware.steal_fraction((50, 1000)) == 0.25  # 100 of the 400 ticks since
    assert hardware.steal_fraction((150, 1400)) is None  # no time passed
    assert hardware.steal_fraction(None) is None


def test_steal_fraction_reads_this_machine() -> None:
    split = hardware.cpu_time_split()
    assert split is not None and 0 <= split[0] <= split[1]
    sum(range(200_000))  # let some CPU time pass
    fraction = hardware.steal_fraction(split)
    assert fraction is None or 0.0 <= fraction <= 1.0
