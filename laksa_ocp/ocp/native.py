"""Native speed for the NLP's derivative kernels: compiled CasADi functions (with an
on-disk cache) and the thread count of the BLAS behind MUMPS.

The exact Hessian and Jacobian of a collocation NLP are assembled from one small
symbolic kernel per collocation point (see
:meth:`~laksa_ocp.ocp.collocation.Transcription.structured_hessian`). CasADi's virtual
machine evaluates such a kernel several times slower than compiled C; compiling it once
with the system C compiler and loading it back with :func:`casadi.external` removes most
of the derivative time of an IPOPT iteration. The shared object is cached under a hash
of the generated source and the compiler flags, so a problem is compiled once per
machine, not once per solve (the key also holds the compiler, its flags and the CasADi
version).

The cache folder is ``$LAKSA_OCP_CACHE`` if set, else ``$XDG_CACHE_HOME/laksa-ocp``
(default ``~/.cache/laksa-ocp``).
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
import warnings
from collections.abc import Sequence
from pathlib import Path

import casadi as ca

#: flags of the kernels' compilation: ``-O1`` compiles a 170k-instruction Hessian kernel
#: in about 20 s and runs it about 9x faster than CasADi's virtual machine; ``-O2``
#: takes ten times longer to compile for no further gain
DEFAULT_FLAGS: tuple[str, ...] = ("-O1",)


def cache_folder() -> Path:
    """Folder of the compiled kernels (created on first use)."""
    env = os.environ.get("LAKSA_OCP_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "laksa-ocp"


def c_compiler() -> str | None:
    """Path of the C compiler used for kernels (``$CC``, else ``cc``/``gcc``/``clang``),
    or ``None`` when the machine has none."""
    for name in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if name and shutil.which(name):
            return shutil.which(name)
    return None


def compile_function(fn: ca.Function, flags: Sequence[str] = DEFAULT_FLAGS) -> ca.Function:
    """``fn`` as compiled C, loaded back with :func:`casadi.external`.

    Parameters
    ----------
    fn
        A CasADi function without free variables (typically an SX kernel).
    flags
        Compiler flags (default :data:`DEFAULT_FLAGS`).

    Returns
    -------
    casadi.Function
        The compiled function (same name, inputs and outputs), or ``fn`` itself with a
        warning when no C compiler is found or the compilation fails: a solve is slower
        then, never wrong.
    """
    cc = c_compiler()
    if cc is None:
        warnings.warn("no C compiler found (set CC): derivative kernels stay interpreted", stacklevel=2)
        return fn
    name = fn.name()
    with tempfile.TemporaryDirectory() as tmp:
        source = Path(tmp) / f"{name}.c"
        cg = ca.CodeGenerator(source.name, {"with_header": False})
        cg.add(fn)
        cg.generate(tmp + os.sep)
        code = source.read_bytes()
        stamp = " ".join([cc, *flags, ca.__version__])
        key = hashlib.sha256(code + stamp.encode()).hexdigest()[:24]
        folder = cache_folder()
        target = folder / f"{name}_{key}.so"
        if not target.exists():
            folder.mkdir(parents=True, exist_ok=True)
            partial = Path(tmp) / target.name
            cmd = [cc, *flags, "-fPIC", "-shared", str(source), "-o", str(partial), "-lm"]
            run = subprocess.run(cmd, capture_output=True, text=True)
            if run.returncode != 0:
                warnings.warn(
                    f"compiling kernel '{name}' failed ({' '.join(cmd)}): {run.stderr.strip()[:500]}; "
                    "it stays interpreted",
                    stacklevel=2,
                )
                return fn
            # atomic: concurrent solves never load a half-written object
            staged = folder / f".{target.name}.{os.getpid()}"
            shutil.copyfile(partial, staged)
            os.replace(staged, target)
    return ca.external(name, str(target))


def limit_blas_threads(threads: int) -> bool:
    """Set the thread count of the OpenBLAS that CasADi's MUMPS links against.

    MUMPS factorises the small, very sparse KKT systems of a collocation NLP; extra
    BLAS threads there do not speed it up but spin on the other cores (on two cores they
    doubled the CPU time of a solve). ``threads <= 0`` leaves the library alone.

    Returns
    -------
    bool
        Whether CasADi's OpenBLAS was found and set.
    """
    if threads <= 0:
        return False
    folder = Path(ca.__file__).parent
    for lib in sorted(folder.glob("libcasadi-tp-openblas.so*")) + sorted(folder.glob("libopenblas*.so*")):
        try:
            handle = ctypes.CDLL(str(lib))
            handle.openblas_set_num_threads(int(threads))
            return True
        except (OSError, AttributeError):
            continue
    return False
