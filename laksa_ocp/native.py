"""Compiled model functions: CasADi code generation, the system C compiler and an
on-disk cache of the shared objects.

CasADi's virtual machine evaluates a symbolic (SX) function several times slower than
the same expression graph compiled to C. :func:`compile_functions` generates C for a
group of functions (:class:`casadi.CodeGenerator`), compiles them into one shared object
with the system C compiler and loads each back with :func:`casadi.external`. The object
is cached under a hash of the generated source, the compiler (its path and version
line), the flags and the CasADi version, so a model structure is compiled once per
machine: a later process, or another model of the same structure, loads it from disk.
The first build of a group prints its compile time on standard error.

Switches
--------
* ``$LAKSA_OCP_COMPILE``: ``0``, ``off``, ``no``, ``false`` or ``interpret`` keeps every
  model function in CasADi's interpreter (nothing is compiled); unset or anything else:
  compiled.
* ``$LAKSA_OCP_CACHE``: the cache folder (default ``$XDG_CACHE_HOME/laksa-ocp``, i.e.
  ``~/.cache/laksa-ocp``).
* ``$CC``: the C compiler (default the first of ``cc``, ``gcc``, ``clang`` on the path).
  Without one, a one-line notice is printed once and the functions stay interpreted:
  slower, never different.

Flags
-----
``-O1`` (:data:`DEFAULT_FLAGS`) is the level of the hot point functions: a right-hand
side of a few thousand instructions compiles in one to three seconds and runs six to
eight times faster than in the virtual machine. gcc's optimiser grows faster than
linearly with the length of a straight-line function, nearly all of it in the register
allocation after the dominator optimisations have lengthened the live ranges: the
19k-instruction right-hand side of KiteFlex with 8 rods took 11.1 s of compiler CPU at
``-O1`` and 5.1 s at ``-O1 -fno-tree-dominator-opts`` (:data:`LARGE_FLAGS`), which runs
as fast (9.0 against 9.8 us, both 3.7 times faster than ``-O0``) and gives the same bits
(no floating-point optimisation is involved: dominator optimisations only merge
redundant expressions and thread jumps). With 12 rods (42.6k instructions) the same
flags took 17.4 s of compiler CPU against 3.4 s at ``-O0`` and ran 27 us against
90-117 us, again the same bits. (Cutting such a body into functions of 3000 statements
each, the locals carried in an array, did not compile faster: gcc's time is spread over
the whole body, not in a per-function quadratic pass.) gcc's time still grows faster
than the size at these flags (a 58k-instruction group of three functions took 44 s of
CPU on a loaded machine, 45k 23 s), so :func:`flags_for` compiles a group whose largest
function has more than :data:`LARGE_INSTRUCTIONS` instructions with :data:`LARGE_FLAGS`
while the group has at most :data:`HUGE_INSTRUCTIONS` in all, and larger groups with
:data:`HUGE_FLAGS`
(``-O0``). Compilers other than gcc get ``-O1`` / ``-O0`` alone.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import hashlib
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Collection, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

#: flags of the hot point functions (right-hand sides, outputs, residuals)
DEFAULT_FLAGS: tuple[str, ...] = ("-O1",)
#: flags of a group with a function above :data:`LARGE_INSTRUCTIONS` instructions (gcc;
#: the option is dropped for other compilers)
LARGE_FLAGS: tuple[str, ...] = ("-O1", "-fno-tree-dominator-opts")
#: instruction count of a function above which its group is compiled with
#: :data:`LARGE_FLAGS`
LARGE_INSTRUCTIONS = 20_000
#: flags of a group of more than :data:`HUGE_INSTRUCTIONS` instructions in all
HUGE_FLAGS: tuple[str, ...] = ("-O0",)
#: instruction count above which a group is compiled with :data:`HUGE_FLAGS`
HUGE_INSTRUCTIONS = 50_000
#: instruction count of a group above which it is not compiled (gcc would take more
#: than about 30 s even at ``-O0``: 359k instructions took 57 s on a loaded machine,
#: the KiteFlex fly-gen point kernels, 254k once common subexpressions are merged,
#: 43 s; a 179k group 25-48 s depending on the load)
MAX_INSTRUCTIONS = 200_000

_OFF = {"0", "off", "no", "false", "interpret", "interpreter"}
_notices: set[str] = set()


def notice(message: str) -> None:
    """Print ``message`` once per process on standard error (prefixed ``laksa-ocp:``)."""
    if message not in _notices:
        _notices.add(message)
        print(f"laksa-ocp: {message}", file=sys.stderr, flush=True)


def compilation_enabled() -> bool:
    """Whether model functions are compiled (``$LAKSA_OCP_COMPILE`` not off)."""
    return os.environ.get("LAKSA_OCP_COMPILE", "1").strip().lower() not in _OFF


def cache_folder() -> Path:
    """Folder of the compiled objects (created on first use)."""
    env = os.environ.get("LAKSA_OCP_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "laksa-ocp"


def c_compiler() -> str | None:
    """Path of the C compiler (``$CC``, else ``cc``/``gcc``/``clang``), or ``None`` when
    the machine has none."""
    for name in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if name and shutil.which(name):
            return shutil.which(name)
    return None


@functools.lru_cache(maxsize=8)
def compiler_identity(cc: str) -> str:
    """``cc``'s path and the first line of ``cc --version`` (part of the cache key)."""
    try:
        run = subprocess.run([cc, "--version"], capture_output=True, text=True, timeout=30)
        first = (run.stdout or run.stderr).strip().splitlines()
        return f"{cc} {first[0] if first else ''}"
    except (OSError, subprocess.SubprocessError):
        return cc


def flags_for(functions: Sequence[ca.Function], cc: str | None = None) -> tuple[str, ...]:
    """The flags of a group: :data:`DEFAULT_FLAGS` while its largest function has at
    most :data:`LARGE_INSTRUCTIONS` instructions, else :data:`LARGE_FLAGS` while the
    whole group has at most :data:`HUGE_INSTRUCTIONS`, else :data:`HUGE_FLAGS`;
    gcc-only options are left out when ``cc`` (default :func:`c_compiler`) is not gcc."""
    sizes = [_instructions(f) for f in functions]
    if max(sizes, default=0) <= LARGE_INSTRUCTIONS:
        return DEFAULT_FLAGS
    if sum(sizes) > HUGE_INSTRUCTIONS:
        return HUGE_FLAGS
    cc = cc or c_compiler()
    if cc is not None and not is_gcc(cc):
        return tuple(f for f in LARGE_FLAGS if not f.startswith("-fno-tree"))
    return LARGE_FLAGS


@functools.lru_cache(maxsize=8)
def is_gcc(cc: str) -> bool:
    """Whether ``cc`` is GNU gcc (its ``--version`` names the Free Software Foundation;
    clang's does not)."""
    try:
        run = subprocess.run([cc, "--version"], capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.SubprocessError):
        return False
    text = run.stdout + run.stderr
    return "Free Software Foundation" in text and "clang" not in text.lower()


def _instructions(fn: ca.Function) -> int:
    try:
        return int(fn.n_instructions())
    except RuntimeError:  # not an SX function
        return 0


def as_sx(fn: ca.Function) -> ca.Function | None:
    """``fn`` as an SX function, whose instructions are those of its C code: ``fn``
    itself, or its expansion where ``fn`` is an MX function (the generated code holds the
    SX functions it calls, while the MX graph counts only its few call instructions);
    ``None`` when the MX function cannot be expanded (it calls an integrator, an
    external...)."""
    if fn.is_a("SXFunction"):
        return fn
    try:
        return fn.expand()
    except RuntimeError:
        return None


def instruction_count(fn: ca.Function) -> int | None:
    """Instructions of ``fn`` as C code (of :func:`as_sx`; ``None`` where it has none)."""
    sx = as_sx(fn)
    return None if sx is None else int(sx.n_instructions())


_BATCH_TEMPLATE = """
/* the argument, result and work arrays of one {name} call (1 if an allocation failed;
   the caller frees them) */
static int {name}_work_arrays(const casadi_real*** a, casadi_real*** r, casadi_int** iw,
                              casadi_real** w) {{
  casadi_int sz_arg, sz_res, sz_iw, sz_w;
  {name}_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
  if (sz_arg < {n_in}) sz_arg = {n_in};
  if (sz_res < 1) sz_res = 1;
  *a = (const casadi_real**) malloc(sz_arg * sizeof(casadi_real*));
  *r = (casadi_real**) malloc(sz_res * sizeof(casadi_real*));
  *iw = (casadi_int*) malloc((sz_iw > 0 ? sz_iw : 1) * sizeof(casadi_int));
  *w = (casadi_real*) malloc((sz_w > 0 ? sz_w : 1) * sizeof(casadi_real));
  return !*a || !*r || !*iw || !*w;
}}
/* {name} at n points: input i at arg[i] + k * stride[i] (stride 0: shared), output
   k at out + k * {n_out}; one work array for all points */
CASADI_SYMBOL_EXPORT int {name}_batch(casadi_int n, const casadi_real** arg,
                                       const casadi_int* stride, casadi_real* out) {{
  casadi_int k, i;
  const casadi_real** a;
  casadi_real** r;
  casadi_int* iw;
  casadi_real* w;
  int flag = {name}_work_arrays(&a, &r, &iw, &w);
  for (k = 0; k < n && !flag; ++k) {{
    for (i = 0; i < {n_in}; ++i) a[i] = arg[i] + k * stride[i];
    r[0] = out + k * {n_out};
    if ({name}(a, r, iw, w, 0)) flag = 1;
  }}
  free(a); free(r); free(iw); free(w);
  return (int) flag;
}}

/* {name} at n points as above, component i of point k scaled by scale[i] and written
   to out[base[i] + k * step[i]] (a caller's layout, e.g. one row per signal) */
CASADI_SYMBOL_EXPORT int {name}_scatter(casadi_int n, const casadi_real** arg,
                                         const casadi_int* stride, casadi_real* out,
                                         const casadi_int* base, const casadi_int* step,
                                         const casadi_real* scale) {{
  casadi_int k, i;
  const casadi_real** a;
  casadi_real** r;
  casadi_int* iw;
  casadi_real *w, *tmp;
  int flag = {name}_work_arrays(&a, &r, &iw, &w);
  tmp = (casadi_real*) malloc(({n_out} > 0 ? {n_out} : 1) * sizeof(casadi_real));
  if (!tmp) flag = 1;
  for (k = 0; k < n && !flag; ++k) {{
    for (i = 0; i < {n_in}; ++i) a[i] = arg[i] + k * stride[i];
    r[0] = tmp;
    if ({name}(a, r, iw, w, 0)) flag = 1;
    for (i = 0; i < {n_out}; ++i) out[base[i] + k * step[i]] = tmp[i] * scale[i];
  }}
  free(a); free(r); free(iw); free(w); free(tmp);
  return (int) flag;
}}
"""


class BatchedFunction:
    """A compiled one-output function evaluated at many points in one C call.

    ``fn(n, *inputs)`` takes each input as an array of ``n`` points (shape ``(n, size)``,
    C order) or, for inputs given in ``shared``, one point; returns ``(n, nnz_out)``.
    Input and output must be dense.
    """

    def __init__(self, library: ctypes.CDLL, fn: ca.Function, shared: Collection[int]):
        self.name = fn.name()
        self._call = getattr(library, f"{self.name}_batch")
        self._call.restype = ctypes.c_int
        self._call.argtypes = [
            ctypes.c_longlong,
            ctypes.POINTER(ctypes.POINTER(ctypes.c_double)),
            ctypes.POINTER(ctypes.c_longlong),
            ctypes.POINTER(ctypes.c_double),
        ]
        self._scatter = getattr(library, f"{self.name}_scatter")
        self._scatter.restype = ctypes.c_int
        self._scatter.argtypes = [
            *self._call.argtypes,
            ctypes.POINTER(ctypes.c_longlong),
            ctypes.POINTER(ctypes.c_longlong),
            ctypes.POINTER(ctypes.c_double),
        ]
        self.sizes = [fn.nnz_in(i) for i in range(fn.n_in())]
        self.shared = set(shared)
        self.n_out = fn.nnz_out(0)

    def _inputs(self, n: int, inputs: Sequence[np.ndarray]) -> tuple:
        arrays = [np.ascontiguousarray(a, dtype=float) for a in inputs]
        for i, (a, size) in enumerate(zip(arrays, self.sizes, strict=True)):
            want = size if i in self.shared else n * size
            if a.size != want:
                raise ValueError(f"{self.name}: input {i} has {a.size} values, expected {want}")
        ptr = ctypes.POINTER(ctypes.c_double)
        args = (ptr * len(arrays))(*[a.ctypes.data_as(ptr) for a in arrays])
        strides = (ctypes.c_longlong * len(arrays))(
            *[0 if i in self.shared else s for i, s in enumerate(self.sizes)]
        )
        return arrays, args, strides  # the arrays keep the pointers valid

    def __call__(self, n: int, *inputs: np.ndarray) -> np.ndarray:
        _, args, strides = self._inputs(n, inputs)
        out = np.empty((n, self.n_out))
        if self._call(n, args, strides, out.ctypes.data_as(ctypes.POINTER(ctypes.c_double))):
            raise RuntimeError(f"{self.name}: evaluation failed")
        return out

    def scatter(
        self,
        n: int,
        inputs: Sequence[np.ndarray],
        out: np.ndarray,
        base: np.ndarray,
        step: np.ndarray,
        scale: np.ndarray,
    ) -> None:
        """Evaluate at ``n`` points and write component ``i`` of point ``k``, times
        ``scale[i]``, to ``out.flat[base[i] + k * step[i]]`` (``out``: a contiguous float
        array; one pass, no intermediate table)."""
        _, args, strides = self._inputs(n, inputs)
        base = np.ascontiguousarray(base, dtype=np.int64)
        step = np.ascontiguousarray(step, dtype=np.int64)
        scale = np.ascontiguousarray(scale, dtype=float)
        if not (out.flags.c_contiguous and out.dtype == float):
            raise ValueError(f"{self.name}: out must be a contiguous float array")
        if not base.size == step.size == scale.size == self.n_out:
            raise ValueError(f"{self.name}: layout of {base.size} components, expected {self.n_out}")
        if n > 0 and (base.min() < 0 or int(np.max(base + (n - 1) * step)) >= out.size):
            raise ValueError(f"{self.name}: layout outside the output array")
        ll, dbl = ctypes.POINTER(ctypes.c_longlong), ctypes.POINTER(ctypes.c_double)
        flag = self._scatter(
            n,
            args,
            strides,
            out.ctypes.data_as(dbl),
            base.ctypes.data_as(ll),
            step.ctypes.data_as(ll),
            scale.ctypes.data_as(dbl),
        )
        if flag:
            raise RuntimeError(f"{self.name}: evaluation failed")


@dataclass(frozen=True, eq=False)
class CompiledGroup:
    """Functions compiled together (see :func:`compile_group`).

    Attributes
    ----------
    functions
        By name: the compiled functions, or the originals where nothing was compiled.
    batched
        By name: the C loops over points (:class:`BatchedFunction`) of the functions
        asked for (empty where nothing was compiled).
    compiled
        Whether the group runs as compiled C.
    """

    functions: dict[str, ca.Function]
    batched: dict[str, BatchedFunction] = field(default_factory=dict)
    compiled: bool = False


def compile_group(
    functions: Sequence[ca.Function],
    *,
    label: str,
    flags: Sequence[str] | None = None,
    finite_differences: Collection[str] = (),
    batched: Mapping[str, Collection[int]] | None = None,
    force: bool = False,
) -> CompiledGroup:
    """``functions`` compiled into one shared object (cached) and loaded back.

    Parameters
    ----------
    functions
        CasADi functions without free variables, with distinct names.
    label
        Name of the group (file name of the object and the compile-time message), e.g.
        ``"kite_surf_system"``.
    flags
        Compiler flags; default :func:`flags_for` the group.
    finite_differences
        Names of the functions CasADi may differentiate by forward finite differences
        (``enable_fd``): for integrators that only need an approximate Newton matrix.
        A derivative of any other compiled function is an error.
    batched
        ``{name: shared inputs}``: dense one-output functions that also get a C loop
        over points (:class:`BatchedFunction`); the indices are those of the inputs
        shared by all points.
    force
        Compile even when ``$LAKSA_OCP_COMPILE`` turns compilation off (a caller that
        was asked explicitly for compiled functions).

    Returns
    -------
    CompiledGroup
        The compiled functions, or the originals when compilation is off
        (``$LAKSA_OCP_COMPILE``), no C compiler is found (a one-line notice) or the
        compilation fails (a notice with the compiler's message): slower then, never
        wrong.
    """
    functions = list(functions)
    original = CompiledGroup({f.name(): f for f in functions})
    if not functions or not (force or compilation_enabled()):
        return original
    cc = c_compiler()
    if cc is None:
        notice("no C compiler found (set CC): model functions run in CasADi's interpreter")
        return original
    size = sum(_instructions(f) for f in functions)
    if size > MAX_INSTRUCTIONS:
        notice(
            f"{label} has {size} instructions, too many to compile quickly: it runs in CasADi's interpreter"
        )
        return original
    flags = tuple(flags_for(functions, cc) if flags is None else flags)
    batched = dict(batched or {})
    safe = "".join(ch if ch.isalnum() or ch == "_" else "_" for ch in label)
    with tempfile.TemporaryDirectory() as tmp:
        source = Path(tmp) / f"{safe}.c"
        cg = ca.CodeGenerator(source.name, {"with_header": False})
        for fn in functions:
            cg.add(fn)
        cg.generate(tmp + os.sep)
        if batched:
            fns = original.functions
            loops = [
                _BATCH_TEMPLATE.format(name=n, n_in=fns[n].n_in(), n_out=fns[n].nnz_out(0)) for n in batched
            ]
            with open(source, "a") as fh:
                fh.write("\n#include <stdlib.h>\n" + "".join(loops))
        code = source.read_bytes()
        stamp = "\n".join([compiler_identity(cc), " ".join(flags), ca.__version__])
        key = hashlib.sha256(code + stamp.encode()).hexdigest()[:24]
        folder = cache_folder()
        target = folder / f"{safe}_{key}.so"
        if not target.exists():
            folder.mkdir(parents=True, exist_ok=True)
            partial = Path(tmp) / target.name
            cmd = [cc, *flags, "-fPIC", "-shared", str(source), "-o", str(partial), "-lm"]
            t0, c0 = time.perf_counter(), _children_cpu()
            run = subprocess.run(cmd, capture_output=True, text=True)
            wall, cpu = time.perf_counter() - t0, _children_cpu() - c0
            if run.returncode != 0:
                notice(
                    f"compiling '{label}' failed ({' '.join(cmd[: 1 + len(flags)])} ...): "
                    f"{run.stderr.strip()[:300]}; it runs in CasADi's interpreter"
                )
                return original
            # atomic: concurrent processes never load a half-written object
            staged = folder / f".{target.name}.{os.getpid()}"
            shutil.copyfile(partial, staged)
            os.replace(staged, target)
            took = f"{wall:.1f} s" if math.isnan(cpu) else f"{wall:.1f} s ({cpu:.1f} s CPU)"
            print(
                f"laksa-ocp: compiled {label} ({len(functions)} functions, {size} instructions) "
                f"in {took} with {Path(cc).name} {' '.join(flags)}; cached in {folder}",
                file=sys.stderr,
                flush=True,
            )
    fd = {"enable_fd": True, "fd_method": "forward"}
    loaded = {
        f.name(): ca.external(f.name(), str(target), fd if f.name() in finite_differences else {})
        for f in functions
    }
    library = ctypes.CDLL(str(target)) if batched else None
    loops_by_name = {n: BatchedFunction(library, original.functions[n], sh) for n, sh in batched.items()}
    return CompiledGroup(loaded, loops_by_name, True)


def _children_cpu() -> float:
    """User + system CPU seconds of the finished child processes (the compiler's time,
    which a loaded machine does not inflate as it does the wall time); NaN where the
    platform has no ``resource`` module (Windows)."""
    try:
        import resource
    except ImportError:
        return math.nan
    use = resource.getrusage(resource.RUSAGE_CHILDREN)
    return use.ru_utime + use.ru_stime


def compile_functions(
    functions: Sequence[ca.Function],
    *,
    label: str,
    flags: Sequence[str] | None = None,
    finite_differences: Collection[str] = (),
) -> list[ca.Function]:
    """The functions of :func:`compile_group`, in the order given."""
    group = compile_group(functions, label=label, flags=flags, finite_differences=finite_differences)
    return [group.functions[f.name()] for f in functions]


class BufferedCall:
    """Zero-copy evaluation of a CasADi function on NumPy buffers.

    Converting CasADi's dense results to NumPy costs about 0.5 us a number, more than
    an integrator spends per output point; :meth:`casadi.Function.buffer` lets the
    function read and write NumPy arrays directly.

    Parameters
    ----------
    fn
        The function (e.g. an integrator).
    inputs, outputs
        Names of the inputs set and the outputs read; the others are zero / not
        computed.
    """

    def __init__(self, fn: ca.Function, inputs: Sequence[str], outputs: Sequence[str]):
        self.fn = fn
        self._buf, self._eval = fn.buffer()
        self._args = {n: np.zeros(fn.nnz_in(n)) for n in inputs}
        self._res = {n: np.zeros(fn.nnz_out(n)) for n in outputs}
        for n, a in self._args.items():
            self._buf.set_arg(fn.index_in(n), memoryview(a))
        for n, a in self._res.items():
            self._buf.set_res(fn.index_out(n), memoryview(a))

    def input_buffer(self, name: str) -> np.ndarray:
        """The array the function reads input ``name`` from (write into it, then
        :meth:`evaluate`)."""
        return self._args[name]

    def output_buffer(self, name: str) -> np.ndarray:
        """The array the function writes output ``name`` to (overwritten by the next
        :meth:`evaluate`: copy what is kept)."""
        return self._res[name]

    def evaluate(self) -> None:
        """Evaluate on the inputs as they are (no conversion, no copy). Raises what the
        function raises (``RuntimeError``)."""
        self._eval()

    def set_inputs(self, **inputs: np.ndarray | float) -> None:
        """Set inputs kept for the following calls (without evaluating)."""
        for n, v in inputs.items():
            self._args[n][:] = np.ravel(np.asarray(v, dtype=float), order="F")

    def __call__(self, **inputs: np.ndarray | float) -> dict[str, np.ndarray]:
        """Evaluate with the given inputs (the others as last set); returns a copy of
        each output's nonzeros (column-major). Raises what the function raises
        (``RuntimeError``)."""
        self.set_inputs(**inputs)
        self._eval()
        return {n: a.copy() for n, a in self._res.items()}


def compile_function(fn: ca.Function, flags: Sequence[str] | None = None) -> ca.Function:
    """One function compiled and loaded back (see :func:`compile_functions`)."""
    return compile_functions([fn], label=fn.name(), flags=flags)[0]


def _numpy_openblas() -> list[tuple[Callable, Callable]]:
    """``(set, get)`` thread-count functions of the OpenBLAS libraries loaded in this
    process (NumPy's and SciPy's), found through ``/proc/self/maps`` (Linux)."""
    try:
        maps = Path("/proc/self/maps").read_text()
    except OSError:
        return []
    lines = [line for line in maps.splitlines() if "openblas" in line.lower() and "/" in line]
    paths = sorted({line.split()[-1] for line in lines})
    found = []
    for path in paths:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for prefix in ("scipy_openblas", "openblas"):
            for suffix in ("64_", ""):
                setter = getattr(lib, f"{prefix}_set_num_threads{suffix}", None)
                getter = getattr(lib, f"{prefix}_get_num_threads{suffix}", None)
                if setter is not None and getter is not None:
                    found.append((setter, getter))
                    break
            else:
                continue
            break
    return found


@contextlib.contextmanager
def single_blas_thread() -> Iterator[None]:
    """Run the block with NumPy's and SciPy's OpenBLAS on one thread.

    The dense algebra of trims, linearisations and Riccati sweeps works on matrices of
    tens of rows, where extra BLAS threads only spin: on a loaded two-core machine a
    batch of 300 matrix exponentials of 32 x 32 took 11 s with the default threads and
    0.2 s with one. Restores the previous counts afterwards.
    """
    libs = _numpy_openblas()
    before = [int(get()) for _, get in libs]
    for set_threads, _ in libs:
        set_threads(1)
    try:
        yield
    finally:
        for (set_threads, _), n in zip(libs, before, strict=True):
            set_threads(n)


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
