"""Native speed for the NLP's derivative kernels (compiled per-point kernels, the BLAS
thread count behind MUMPS).

The exact Hessian and Jacobian of a collocation NLP are assembled from one small
symbolic kernel per collocation point (see
:meth:`~laksa_ocp.ocp.collocation.Transcription.structured_hessian`). CasADi's virtual
machine evaluates such a kernel several times slower than compiled C; compiling it once
with the system C compiler removes most of the derivative time of an IPOPT iteration.
Compilation and its on-disk cache are those of every model function,
:mod:`laksa_ocp.native`, and so is the choice of flags by size (:func:`kernel_flags`).
"""

from __future__ import annotations

from collections.abc import Sequence

import casadi as ca

from .. import native as _native
from ..native import c_compiler, cache_folder, compile_functions, limit_blas_threads

__all__ = [
    "KERNEL_FLAGS",
    "cache_folder",
    "c_compiler",
    "compile_function",
    "kernel_flags",
    "limit_blas_threads",
]

#: flags of an NLP kernel of at most :data:`laksa_ocp.native.LARGE_INSTRUCTIONS`
#: instructions: such kernels run about 9x faster than in CasADi's virtual machine;
#: ``-O2`` takes several times longer to compile a large kernel for no further gain
KERNEL_FLAGS: tuple[str, ...] = ("-O1",)


def kernel_flags(fn: ca.Function) -> tuple[str, ...]:
    """The compiler flags of the kernel ``fn``: :data:`KERNEL_FLAGS` up to
    :data:`laksa_ocp.native.LARGE_INSTRUCTIONS` instructions (counted in the SX
    expansion of an MX function), above that the size rule of the model functions
    (:func:`laksa_ocp.native.flags_for`: ``-O1 -fno-tree-dominator-opts`` up to
    :data:`laksa_ocp.native.HUGE_INSTRUCTIONS`, then ``-O0``). An MX function that
    cannot be expanded keeps :data:`KERNEL_FLAGS`.

    Every level gives the same bits (no floating-point optimisation is involved; the
    170k-instruction Hessian kernel of ``kite_flex/ap2_pumping`` was compared at
    ``-O0`` and ``-O1 -fno-tree-dominator-opts``); they differ in compile and run time.
    Measured on a shared 2-core machine (compiler CPU seconds, per-call CPU time): that
    Hessian 14.3 s at ``-O0`` against 77.9 s, but 200 against 88 us per call; a
    constraint kernel of the NMPC's shape (the KiteSurf outputs and their Jacobians,
    83k instructions) 5.3 s against 16.2 s at ``-O1``; the NMPC's 90k-instruction
    margins kernel took 780-850 s of wall time at ``-O1`` under load. A caller that
    evaluates a large kernel often enough to repay a longer build passes ``flags``
    to :func:`compile_function`.
    """
    sx = _native.as_sx(fn)
    if sx is None or sx.n_instructions() <= _native.LARGE_INSTRUCTIONS:
        return KERNEL_FLAGS
    return _native.flags_for([sx])


def compile_function(fn: ca.Function, flags: Sequence[str] | None = None) -> ca.Function:
    """``fn`` as compiled C (cached) with ``flags`` (default :func:`kernel_flags`), or
    ``fn`` itself where nothing can be compiled (see
    :func:`laksa_ocp.native.compile_functions`, which prints the first build's compile
    time)."""
    if flags is None and _native.compilation_enabled():  # (an MX expansion is not free)
        flags = kernel_flags(fn)
    return compile_functions([fn], label=fn.name(), flags=flags)[0]
