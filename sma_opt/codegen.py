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


def compile_function(function: ca.Function, flags: tuple[str, ...] = DEFAULT_FLAGS, cache_dir: str | os.PathLike[str] | None = None) -> ca.Function:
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

    Returns
    -------
    casadi.Function
        The compiled Function, with the same inputs and outputs.
    """
    return compile_functions([function], flags, cache_dir)[0]


def compile_functions(functions: list[ca.Function], flags: tuple[str, ...] = DEFAULT_FLAGS,
                      cache_dir: str | os.PathLike[str] | None = None) -> list[ca.Function]:
    """Like :func:`compile_function` for several Functions in one library (one compiler run)."""
    compiler = os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")
    if compiler is None:
        raise CodegenError("no C compiler found (set CC or install gcc) to compile CasADi code")
    folder = Path(cache_dir) if cache_dir else cache_folder()
    folder.mkdir(parents=True, exist_ok=True)
    stem = functions[0].name()
    with tempfile.TemporaryDirectory() as scratch:
        generator = ca.CodeGenerator(f"{stem}.c", {"with_header": False})
        for function in functions:
            generator.add(function)
        c_path = Path(generator.generate(scratch + os.sep))
        source = c_path.read_bytes()
        digest = hashlib.sha256(source + " ".join(flags).encode()).hexdigest()[:16]
        library = folder / f"{stem}_{digest}.so"
        if not library.exists():
            tmp_library = library.with_suffix(f".{os.getpid()}.tmp")
            command = [compiler, *flags, "-shared", "-fPIC", str(c_path), "-o", str(tmp_library), "-lm"]
            done = subprocess.run(command, capture_output=True, text=True)
            if done.returncode != 0:
                raise CodegenError(f"compiling {stem} failed:\n{done.stderr[-2000:]}")
            os.replace(tmp_library, library)
    return [ca.external(function.name(), str(library)) for function in functions]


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
