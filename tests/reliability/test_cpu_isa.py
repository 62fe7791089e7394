"""The CPU vector instruction set is pinned at import (docs/reliability.md, Determinism)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from movgrasp.cpu import OPT_OUT_VARIABLE, PIN_VARIABLES, PINNED_ISA, cpu_has_avx2, pin_vector_isa

_PROBE = "import movgrasp, torch; torch.ones(3).sum(); print(torch.backends.cpu.get_cpu_capability())"
_PLAIN = "import torch; torch.ones(3).sum(); print(torch.backends.cpu.get_cpu_capability())"


def _capability(code: str, **extra: str) -> str:
    env = {k: v for k, v in os.environ.items() if k not in PIN_VARIABLES and k != OPT_OUT_VARIABLE}
    env.update(extra)
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    return done.stdout.strip()


@pytest.mark.skipif(not cpu_has_avx2(), reason="the pin applies to x86-64 CPUs with AVX2 only")
def test_importing_movgrasp_holds_torch_to_avx2():
    assert _capability(_PROBE) == PINNED_ISA


def test_native_opt_out_leaves_the_libraries_choice():
    assert _capability(_PROBE, **{OPT_OUT_VARIABLE: "native"}) == _capability(_PLAIN)


def test_a_variable_the_user_set_is_kept_and_bad_values_are_refused():
    env = {"ATEN_CPU_CAPABILITY": "default"}
    assert pin_vector_isa(env, has_avx2=True)
    assert env["ATEN_CPU_CAPABILITY"] == "default"
    assert env["ONEDNN_MAX_CPU_ISA"] == "AVX2" and env["MKL_ENABLE_INSTRUCTIONS"] == "AVX2"
    assert not pin_vector_isa({}, has_avx2=False)
    off: dict[str, str] = {OPT_OUT_VARIABLE: "Native"}
    assert not pin_vector_isa(off, has_avx2=True) and set(off) == {OPT_OUT_VARIABLE}
    with pytest.raises(ValueError, match=OPT_OUT_VARIABLE):
        pin_vector_isa({OPT_OUT_VARIABLE: "avx512"}, has_avx2=True)
