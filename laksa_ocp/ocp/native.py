"""Native speed for the NLP's derivative kernels (compiled per-point kernels, the BLAS
thread count behind MUMPS).

The exact Hessian and Jacobian of a collocation NLP are assembled from one small
symbolic kernel per collocation point (see
:meth:`~laksa_ocp.ocp.collocation.Transcription.structured_hessian`). CasADi's virtual
machine evaluates such a kernel several times slower than compiled C; compiling it once
with the system C compiler removes most of the derivative time of an IPOPT iteration.
Compilation and its on-disk cache are those of every model function,
:mod:`laksa_ocp.native`.
"""

from __future__ import annotations

from collections.abc import Sequence

import casadi as ca

from ..native import c_compiler, cache_folder, compile_functions, limit_blas_threads

__all__ = ["KERNEL_FLAGS", "cache_folder", "c_compiler", "compile_function", "limit_blas_threads"]

#: flags of the NLP kernels: ``-O1`` compiles a 170k-instruction Hessian kernel in about
#: 20 s and runs it about 9x faster than CasADi's virtual machine; ``-O2`` takes ten
#: times longer to compile for no further gain
KERNEL_FLAGS: tuple[str, ...] = ("-O1",)


def compile_function(fn: ca.Function, flags: Sequence[str] = KERNEL_FLAGS) -> ca.Function:
    """``fn`` as compiled C (cached), or ``fn`` itself where nothing can be compiled
    (see :func:`laksa_ocp.native.compile_functions`)."""
    return compile_functions([fn], label=fn.name(), flags=flags)[0]
