"""Setting the kernel choices before the libraries load, and reading back what they chose."""

from __future__ import annotations

import os
import platform
import sys
import warnings
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

__all__ = ["OPT_OUT", "PINNED", "NumericsWarning", "Pin", "pin", "pinned_env", "state"]

#: ``DQ_NUMERICS=native`` turns pinning off.
OPT_OUT = "DQ_NUMERICS"

#: The CPU features every pinned kernel needs (``/proc/cpuinfo`` flag names).
REQUIRED_FLAGS = ("avx2", "fma")

# numpy's dispatch targets above AVX2 (``numpy.core._multiarray_umath.__cpu_dispatch__``);
# naming one numpy does not dispatch to makes it warn at import, so the list follows its version.
_NUMPY_AVX512 = ("AVX512F", "AVX512CD", "AVX512_KNL", "AVX512_KNM", "AVX512_SKX", "AVX512_CLX", "AVX512_CNL",
                 "AVX512_ICL")
_NUMPY2_AVX512 = ("AVX512_SPR",)

#: The setting each library reads when it loads, and DQ's value: OpenBLAS's Haswell kernels
#: (numpy's and scipy's), numpy's AVX2 ufunc loops, torch's AVX2 kernels, MKL's AVX2 code path
#: (conditional numerical reproducibility), oneDNN up to AVX2.
PINNED: dict[str, str] = {
    "OPENBLAS_CORETYPE": "Haswell",
    "NPY_DISABLE_CPU_FEATURES": " ".join(_NUMPY_AVX512),
    "ATEN_CPU_CAPABILITY": "avx2",
    "MKL_CBWR": "AVX2",
    "ONEDNN_MAX_CPU_ISA": "AVX2",
}
# Which loaded module has already read which settings.
_READ_BY = {"numpy": ("OPENBLAS_CORETYPE", "NPY_DISABLE_CPU_FEATURES"),
            "scipy": ("OPENBLAS_CORETYPE",),
            "torch": ("ATEN_CPU_CAPABILITY", "MKL_CBWR", "ONEDNN_MAX_CPU_ISA")}


class NumericsWarning(RuntimeWarning):
    """DQ could not pin the kernel choices: its results are this CPU's, not every machine's."""


@dataclass(frozen=True)
class Pin:
    """Whether this process computes with the pinned kernels, and if not, why."""

    pinned: bool
    reason: str = ""

    def describe(self) -> str:
        return "pinned (" + ", ".join(f"{k}={v}" for k, v in pinned_env().items()) + ")" if self.pinned \
            else f"not pinned: {self.reason}"


_PIN: Pin | None = None


def pinned_env() -> dict[str, str]:
    """The settings :func:`pin` writes, for processes started elsewhere (a Ray cluster's workers)."""
    env = dict(PINNED)
    try:
        numpy_major = int(metadata.version("numpy").split(".")[0])
    except (metadata.PackageNotFoundError, ValueError):
        numpy_major = 1
    if numpy_major >= 2:
        env["NPY_DISABLE_CPU_FEATURES"] += " " + " ".join(_NUMPY2_AVX512)
    return env


def _cpu_reason() -> str:
    """Why this CPU cannot run the pinned kernels ('' when it can)."""
    if platform.machine().lower() not in ("x86_64", "amd64"):
        return f"{platform.machine()} CPU (the pinned kernels are x86-64's)"
    info = Path("/proc/cpuinfo")
    if not info.is_file():
        return "the CPU's features cannot be read without /proc/cpuinfo"
    flags: set[str] = set()
    for line in info.read_text(errors="replace").splitlines():
        if line.startswith("flags"):
            flags = set(line.partition(":")[2].split())
            break
    missing = [f for f in REQUIRED_FLAGS if f not in flags]
    return f"the CPU lacks {', '.join(missing)}" if missing else ""


def pin() -> Pin:
    """Pin the kernel choices of this process and the processes it starts (once per process).

    Settings can only act before the library reading them loads. When numpy or torch is already
    loaded with other settings, nothing is changed (so this process and its workers compute
    alike) and a :class:`NumericsWarning` says what to do.
    """
    global _PIN
    if _PIN is not None:
        return _PIN
    if os.environ.get(OPT_OUT, "").strip().lower() == "native":
        _PIN = Pin(False, f"{OPT_OUT}=native")
        return _PIN
    reason = _cpu_reason()
    if reason:
        _PIN = Pin(False, reason)
        return _PIN
    env = pinned_env()
    late = sorted({mod for mod, keys in _READ_BY.items() if mod in sys.modules
                   for k in keys if os.environ.get(k) != env[k]})
    if late:
        _PIN = Pin(False, f"{' and '.join(late)} loaded before DQ could pin its kernels")
        settings = " ".join(f"{k}='{v}'" for k, v in env.items())
        warnings.warn(f"DQ's results in this process depend on this CPU: {_PIN.reason}. Import dq_envs before "
                      f"numpy and torch, or start Python with {settings}", NumericsWarning, stacklevel=2)
        return _PIN
    os.environ.update(env)
    _PIN = Pin(True)
    return _PIN


def state() -> dict[str, Any]:
    """What the loaded libraries chose: OpenBLAS core per library, numpy's dispatched loops, torch's level."""
    out: dict[str, Any] = {"pin": pin().describe()}
    if "numpy" in sys.modules:
        import threadpoolctl

        out["blas"] = {Path(i["filepath"]).name: i.get("architecture") for i in threadpoolctl.threadpool_info()
                       if i.get("internal_api") == "openblas"}
        umath = sys.modules.get("numpy.core._multiarray_umath") or sys.modules.get("numpy._core._multiarray_umath")
        if umath is not None:
            out["numpy_dispatch"] = [f for f in umath.__cpu_dispatch__ if umath.__cpu_features__.get(f)]
    if "torch" in sys.modules:
        out["torch_capability"] = sys.modules["torch"].backends.cpu.get_cpu_capability()
    return out
