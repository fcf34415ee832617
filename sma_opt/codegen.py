"""Compile CasADi Functions to native code with the system C compiler, and load them back."""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca

from sma_opt.errors import SmaOptError


class CodegenError(SmaOptError, RuntimeError):
    """The C compiler is missing or failed."""


def compile_function(function: ca.Function, flags: tuple[str, ...] = ("-O2",), cache_dir: str | os.PathLike[str] | None = None) -> ca.Function:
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
        Function is compiled once.

    Returns
    -------
    casadi.Function
        The compiled Function, with the same inputs and outputs.
    """
    compiler = os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")
    if compiler is None:
        raise CodegenError("no C compiler found (set CC or install gcc) to compile CasADi code")
    folder = Path(cache_dir) if cache_dir else Path(tempfile.gettempdir()) / "sma_opt_codegen"
    folder.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as scratch:
        generator = ca.CodeGenerator(f"{function.name()}.c", {"with_header": False})
        generator.add(function)
        c_path = Path(generator.generate(scratch + os.sep))
        source = c_path.read_bytes()
        digest = hashlib.sha256(source + " ".join(flags).encode()).hexdigest()[:16]
        library = folder / f"{function.name()}_{digest}.so"
        if not library.exists():
            tmp_library = library.with_suffix(f".{os.getpid()}.tmp")
            command = [compiler, *flags, "-shared", "-fPIC", str(c_path), "-o", str(tmp_library), "-lm"]
            done = subprocess.run(command, capture_output=True, text=True)
            if done.returncode != 0:
                raise CodegenError(f"compiling {function.name()} failed:\n{done.stderr[-2000:]}")
            os.replace(tmp_library, library)
    return ca.external(function.name(), str(library))
