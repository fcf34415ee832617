"""Compile CasADi Functions to native code with the system C compiler, and load them back."""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca
import numpy as np

from sma_opt.errors import SmaOptError


class CodegenError(SmaOptError, RuntimeError):
    """The C compiler is missing or failed."""


#: -fno-math-errno only stops libm from setting errno (lets gcc inline sqrt); no change in results.
DEFAULT_FLAGS: tuple[str, ...] = ("-O2", "-fno-math-errno")


#: Environment variable naming the folder of compiled libraries (default: ``sma_opt_codegen`` in the temp folder).
CACHE_ENV = "SMA_OPT_CODEGEN_DIR"


def cache_folder() -> Path:
    """Where compiled libraries are kept: ``$SMA_OPT_CODEGEN_DIR`` if set, else ``<temp>/sma_opt_codegen``."""
    chosen = os.environ.get(CACHE_ENV)
    return Path(chosen) if chosen else Path(tempfile.gettempdir()) / "sma_opt_codegen"


def compile_function(function: ca.Function, flags: tuple[str, ...] = DEFAULT_FLAGS, cache_dir: str | os.PathLike[str] | None = None,
                     flush_denormals: bool = True) -> ca.Function:
    """Generate C for ``function``, compile it to a shared library, and load it.

    Parameters
    ----------
    function : casadi.Function
        Any CasADi Function that supports code generation (SX or MX).
    flags : tuple of str
        Optimisation flags for the compiler.
    cache_dir : path, optional
        Where the library is kept; by default a per-user temporary folder. The
        file name includes a hash of the generated code, so an unchanged
        Function is compiled once (default: :func:`cache_folder`).
    flush_denormals : bool
        Evaluate with subnormal numbers flushed to zero (:data:`FLUSH_DENORMALS_PRELUDE`; default true).

    Returns
    -------
    casadi.Function
        The compiled Function, with the same inputs and outputs.
    """
    return compile_functions([function], flags, cache_dir, flush_denormals)[0]


def compile_functions(functions: list[ca.Function], flags: tuple[str, ...] = DEFAULT_FLAGS,
                      cache_dir: str | os.PathLike[str] | None = None, flush_denormals: bool = True) -> list[ca.Function]:
    """Like :func:`compile_function` for several Functions in one library (one compiler run)."""
    stem = functions[0].name()
    with tempfile.TemporaryDirectory() as scratch:
        generator = ca.CodeGenerator(f"{stem}.c", {"with_header": False})
        for function in functions:
            generator.add(function)
        c_path = Path(generator.generate(scratch + os.sep))
        if flush_denormals:
            c_path.write_text(flush_denormals_in(c_path.read_text(), [f.name() for f in functions]))
        library = compile_source(c_path, stem, flags, cache_dir)
    return [ca.external(function.name(), str(library)) for function in functions]


def compile_source(c_path: Path, stem: str, flags: tuple[str, ...] = DEFAULT_FLAGS,
                   cache_dir: str | os.PathLike[str] | None = None, build: bool = True) -> Path | None:
    """The shared library of the C file ``c_path``, ``<cache>/<stem>_<hash>.so`` (the hash of the code and the
    flags): compiled unless it is there (written under a temporary name, then renamed: never half-written).
    ``build=False``: the cached library or None."""
    compiler = os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")
    if compiler is None:
        raise CodegenError("no C compiler found (set CC or install gcc) to compile CasADi code")
    folder = Path(cache_dir) if cache_dir else cache_folder()
    folder.mkdir(parents=True, exist_ok=True)
    digest = hashlib.sha256(Path(c_path).read_bytes() + " ".join(flags).encode()).hexdigest()[:16]
    library = folder / f"{stem}_{digest}.so"
    if not library.exists():
        if not build:
            return None
        tmp_library = library.with_suffix(f".{os.getpid()}.tmp")
        command = [compiler, *flags, "-shared", "-fPIC", str(c_path), "-o", str(tmp_library), "-lm"]
        done = subprocess.run(command, capture_output=True, text=True)
        if done.returncode != 0:
            raise CodegenError(f"compiling {stem} failed:\n{done.stderr[-2000:]}")
        os.replace(tmp_library, library)
    return library


#: Prepended to generated code: flush-to-zero and denormals-are-zero (x86 SSE) for the duration of a call. The
#: models' transition probabilities are exponentials of large negative numbers; their products with other small
#: terms reach subnormal numbers (below 2.2e-308), which x86 processors handle in microcode at about a hundred times
#: the cost of a normal operation: the opposing pair's RTI QP data took 0.81 ms per evaluation against 0.22 ms with
#: them flushed, the same results to the last bit on a recorded state (session 12). The processor's mode is saved on
#: entry and restored on exit, so nothing outside the call changes (what ``-ffast-math``'s crtfastmath.o does for a
#: whole process). Elsewhere than on x86 the macros do nothing.
FLUSH_DENORMALS_PRELUDE = """
#if defined(__SSE2__) || defined(__x86_64__)
#include <xmmintrin.h>
#define SMA_OPT_FLUSH_BEGIN unsigned int sma_opt_csr = _mm_getcsr(); _mm_setcsr(sma_opt_csr | 0x8040);
#define SMA_OPT_FLUSH_END _mm_setcsr(sma_opt_csr);
#else
#define SMA_OPT_FLUSH_BEGIN
#define SMA_OPT_FLUSH_END
#endif
"""


def flush_denormals_in(source: str, names: list[str] | None = None) -> str:
    """``source`` (CasADi's generated C) with each entry point of ``names`` (default: every one) evaluating in
    flush-to-zero mode (:data:`FLUSH_DENORMALS_PRELUDE`); CodegenError if an entry point is not in the form CasADi
    generates."""
    import re

    if names is None:
        names = re.findall(r"CASADI_SYMBOL_EXPORT int (\w+)\(const casadi_real\*\* arg,", source)
        if not names:
            raise CodegenError("flush_denormals: no entry point in the generated code")
    out = source
    for name in names:
        pattern = re.compile(r"(CASADI_SYMBOL_EXPORT int " + re.escape(name) + r"\(const casadi_real\*\* arg, "
                             r"casadi_real\*\* res, casadi_int\* iw, casadi_real\* w, int mem\)\{\n)"
                             r"  return (casadi_f\d+\(arg, res, iw, w, mem\));\n\}")
        out, count = pattern.subn(r"\1  SMA_OPT_FLUSH_BEGIN\n  int flag = \2;\n  SMA_OPT_FLUSH_END\n  return flag;\n}",
                                  out)
        if count != 1:
            raise CodegenError(f"flush_denormals: the entry point of {name} is not in the form CasADi generates "
                               f"({count} matches); compile with flush_denormals=False")
    head, marker, tail = out.partition("#include <math.h>\n")
    if not marker:
        raise CodegenError("flush_denormals: no '#include <math.h>' in the generated code")
    return head + marker + FLUSH_DENORMALS_PRELUDE + tail


class BufferedFunction:
    """Call a CasADi Function on numpy arrays through CasADi's FunctionBuffer.

    A plain ``function(x, u)`` call converts every argument to a ``DM`` and
    back (about 10-30 us); this binds preallocated numpy arrays once and
    evaluates in place (under 1 us for a small compiled Function). Inputs and
    outputs must be dense.

    The arrays returned are the internal output buffers, overwritten by the
    next call: copy them if you keep them.
    """

    def __init__(self, function: ca.Function) -> None:
        for i in range(function.n_in()):
            if not function.sparsity_in(i).is_dense():
                raise ValueError(f"BufferedFunction: input {i} ('{function.name_in(i)}') of {function.name()} is sparse")
        for i in range(function.n_out()):
            if not function.sparsity_out(i).is_dense():
                raise ValueError(f"BufferedFunction: output {i} ('{function.name_out(i)}') of {function.name()} is sparse")
        self.function = function
        self._inputs = [np.zeros(function.nnz_in(i)) for i in range(function.n_in())]
        self._flat_outputs = [np.zeros(function.nnz_out(i)) for i in range(function.n_out())]
        self._outputs = [
            flat.reshape(function.size_out(i), order="F") for i, flat in enumerate(self._flat_outputs)
        ]
        self._buffer, self._evaluate = function.buffer()
        for i, array in enumerate(self._inputs):
            self._buffer.set_arg(i, memoryview(array))
        for i, array in enumerate(self._flat_outputs):
            self._buffer.set_res(i, memoryview(array))

    def __call__(self, *args: np.ndarray) -> list[np.ndarray]:
        if len(args) != len(self._inputs):
            raise TypeError(f"{self.function.name()} takes {len(self._inputs)} inputs, got {len(args)}")
        for i, (target, value) in enumerate(zip(self._inputs, args)):
            flat = np.ravel(np.asarray(value, dtype=float), order="F")
            if flat.size != target.size:
                raise ValueError(
                    f"{self.function.name()}: input '{self.function.name_in(i)}' needs {target.size} values, got {flat.size}"
                )
            target[:] = flat
        self._evaluate()
        return self._outputs

    def stats(self) -> dict:
        """Statistics of the last evaluation (e.g. an integrator's step counts), as ``Function.stats()`` gives."""
        return self._buffer.stats()
