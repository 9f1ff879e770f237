"""The training precision follows what the CPU runs natively."""

from __future__ import annotations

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
