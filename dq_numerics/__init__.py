"""The floating-point environment DQ computes in: one kernel choice on every x86-64 CPU.

Several libraries DQ's results pass through pick their code by the CPU they run on, and the
picks round differently in the last bit. In a closed loop (a controller, contact dynamics, an
operator reacting to the state) a last-bit difference grows into another episode. The libraries
involved:

* numpy's OpenBLAS and scipy's OpenBLAS (numba's ``np.dot`` and ``np.linalg`` call scipy's), in
  robosuite's controller, in the fast path's compiled control step and in the operators;
* numpy's own ufunc loops (its AVX-512 loops for ``sin``, ``cos``, ``exp``... round otherwise
  than its AVX2 and baseline loops);
* torch's CPU kernels (ATen's capability level), MKL's GEMM and oneDNN's convolutions, in policy
  inference.

:func:`pin` fixes each choice to the one every x86-64 CPU with AVX2 and FMA can run (Intel
Haswell and later, AMD Zen and later) through the settings these libraries read when they load:
``OPENBLAS_CORETYPE``, ``NPY_DISABLE_CPU_FEATURES``, ``ATEN_CPU_CAPABILITY``, ``MKL_CBWR``,
``ONEDNN_MAX_CPU_ISA`` (:data:`PINNED`). ``import dq_envs`` and the ``dq`` command call it before
numpy loads; processes DQ starts inherit the settings (local workers) or receive them (Ray's
``runtime_env``). :func:`state` reads what the loaded libraries actually chose.

``DQ_NUMERICS=native`` leaves every library its own choice (results are then this CPU's).
"""

from dq_numerics.pinning import OPT_OUT, PINNED, NumericsWarning, Pin, pin, pinned_env, state

__all__ = ["OPT_OUT", "PINNED", "NumericsWarning", "Pin", "pin", "pinned_env", "state"]
