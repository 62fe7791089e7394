"""One CPU vector instruction set for every torch kernel, so results agree across machines.

torch, oneDNN and MKL choose their kernels by what the CPU offers (AVX2, AVX512, ...), and the
kernels round their sums differently; one training run magnifies the last bit into other weights
and other closed-loop results (docs/reliability.md, Determinism). Importing :mod:`movgrasp` calls
:func:`pin_vector_isa` before torch runs a kernel, so on every x86-64 machine with AVX2 the stages
compute the same bits. ``MOVGRASP_CPU_ISA=native`` leaves the choice to the libraries (faster on
some machines, not comparable with ``dvc.lock``). This module never imports torch.
"""

from __future__ import annotations

import os
import platform
from collections.abc import MutableMapping

#: The capability ``torch.backends.cpu.get_cpu_capability()`` reports once pinned.
PINNED_ISA = "AVX2"
#: The variable that opts out (``native``) or keeps the pin (``avx2``, the default).
OPT_OUT_VARIABLE = "MOVGRASP_CPU_ISA"
#: What each library reads, once, when it first needs a kernel.
PIN_VARIABLES = {"ATEN_CPU_CAPABILITY": "avx2", "ONEDNN_MAX_CPU_ISA": "AVX2", "MKL_ENABLE_INSTRUCTIONS": "AVX2"}


def cpu_has_avx2(cpuinfo: str = "/proc/cpuinfo") -> bool:
    """Whether this is an x86-64 CPU that lists the ``avx2`` flag (False where it cannot tell)."""
    if platform.machine().lower() not in ("x86_64", "amd64"):
        return False
    try:
        with open(cpuinfo, encoding="utf-8", errors="replace") as handle:
            for line in handle:
                if line.startswith("flags"):
                    return "avx2" in line.split(":", 1)[-1].split()
    except OSError:
        return False
    return False


def pin_vector_isa(environ: MutableMapping[str, str] = os.environ, has_avx2: bool | None = None) -> bool:
    """Hold torch, oneDNN and MKL to AVX2; returns whether the pin is set.

    A variable the user has set already is left as it is. Nothing is set on a CPU without AVX2
    (there the libraries' own choice is the only one) or with ``MOVGRASP_CPU_ISA=native``.
    """
    choice = environ.get(OPT_OUT_VARIABLE, "avx2").strip().lower()
    if choice not in ("avx2", "native"):
        raise ValueError(f"{OPT_OUT_VARIABLE}={environ[OPT_OUT_VARIABLE]!r}: expected 'avx2' (the default) or 'native'")
    if choice == "native" or not (cpu_has_avx2() if has_avx2 is None else has_avx2):
        return False
    for key, value in PIN_VARIABLES.items():
        environ.setdefault(key, value)
    return True


__all__ = ["OPT_OUT_VARIABLE", "PINNED_ISA", "PIN_VARIABLES", "cpu_has_avx2", "pin_vector_isa"]
