"""Output paths checked before anything runs: never an input, never unwritable.

The command line calls :func:`check_outputs` with every file a command reads and every
file it will write, before it loads a model or runs a step. An output that is the same
file as an input (after resolving symlinks and relative paths; a log's JSON sidecar
counts as an input), two outputs that are the same file, an output whose folder is a
file or is not writable, or an output that is an existing folder, raise
:class:`OutputPathError` naming the option and the path, so no input is ever overwritten
and no run is wasted on a file that cannot be written.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path

from sma_opt.errors import SmaOptError


class OutputPathError(SmaOptError, ValueError):
    """An output path that would overwrite an input, or cannot be written."""


def _resolved(path: str | os.PathLike[str]) -> Path:
    return Path(os.path.abspath(Path(path).expanduser())).resolve(strict=False)


def _same_file(a: Path, b: Path) -> bool:
    if a == b:
        return True
    try:
        return os.path.samefile(a, b)  # hard links, case-insensitive file systems
    except OSError:
        return False


def _check_creatable(option: str, shown, path: Path) -> None:
    """Raise OutputPathError unless the first existing folder at or above ``path`` is a writable folder (the atomic
    writers create the missing ones); ``shown`` is the path as the user gave it, for the message."""
    probe = path
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if not probe.is_dir():
        raise OutputPathError(f"{option} '{shown}': '{probe}' is a file, not a folder")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise OutputPathError(f"{option} '{shown}': the folder '{probe}' is not writable")


def _check_writable(option: str, path: Path) -> None:
    if path.is_dir():
        raise OutputPathError(f"{option} '{path}' is a folder; give a file name")
    _check_creatable(option, path, path.parent)
    if path.exists() and not os.access(path, os.W_OK):
        raise OutputPathError(f"{option} '{path}' exists and is not writable")


@contextlib.contextmanager
def _system_refusal_named(option: str, given: str | os.PathLike[str]) -> Iterator[None]:
    """Turn an OSError of probing ``given`` (a name too long, a component the system refuses) into an
    OutputPathError naming ``option``: such a path can never be written."""
    try:
        yield
    except OSError as exc:
        raise OutputPathError(f"{option} '{given}': {exc.strerror or exc}") from None


def check_folder(option: str, folder: str | os.PathLike[str]) -> None:
    """Raise OutputPathError unless ``folder`` is, or can be made, a writable folder."""
    with _system_refusal_named(option, folder):
        path = _resolved(folder)
        if path.exists() and not path.is_dir():
            raise OutputPathError(f"{option} '{folder}' is a file, not a folder")
        _check_creatable(option, folder, path)


class Sidecar(type(Path())):  # type: ignore[misc]
    """A log's sidecar path: protected even while it does not exist (writing it would give the log new metadata)."""


def log_inputs(logs: Iterable[str | os.PathLike[str]]) -> list[Path]:
    """The files a log reading touches: each log and its JSON sidecar (``run.csv`` -> ``run.json``)."""
    files: list[Path] = []
    for log in logs:
        path = Path(log)
        files.append(path)
        if path.suffix.lower() != ".json":
            files.append(Sidecar(path.with_suffix(".json")))
    return files


#: File types a figure may be written as (matplotlib's savefig formats, by suffix; it picks the format from the suffix).
FIGURE_SUFFIXES = (".png", ".pdf", ".svg", ".svgz", ".jpg", ".jpeg", ".eps", ".ps", ".tif", ".tiff", ".webp", ".gif")


def check_figure(option: str, path: str | os.PathLike[str]) -> None:
    """Raise OutputPathError unless ``path`` ends in a figure type matplotlib writes (:data:`FIGURE_SUFFIXES`)."""
    suffix = Path(path).suffix.lower()
    if suffix not in FIGURE_SUFFIXES:
        raise OutputPathError(f"{option} '{path}': a figure is written as {', '.join(FIGURE_SUFFIXES)}, chosen by the "
                              f"suffix; got {suffix or 'no suffix'}")


def check_outputs(inputs: Iterable[str | os.PathLike[str] | None],
                  outputs: Mapping[str, str | os.PathLike[str] | None], figures: Iterable[str] = ("--plot",)) -> None:
    """Refuse outputs that are inputs, that coincide, or that cannot be written.

    Parameters
    ----------
    inputs : iterable of paths
        Every file the command reads. ``None`` entries and paths that do not exist (a built-in
        set's name) are skipped, except a log's sidecar (:func:`log_inputs`), which is protected
        even before it exists.
    outputs : mapping of option -> path
        Every file the command writes, keyed by the option that names it (``"--out"``);
        ``None`` entries are skipped.
    figures : iterable of str
        The options among ``outputs`` that name figures (checked by :func:`check_figure`).

    Raises
    ------
    OutputPathError
        Naming the option, the path and the input it would overwrite, or why it cannot be written.
    """
    readable = [(Path(p), _resolved(p)) for p in inputs
                if p is not None and str(p) != "" and (isinstance(p, Sidecar) or Path(p).exists())]
    seen: dict[Path, str] = {}
    for option, given in outputs.items():
        if given is None or str(given) == "":
            continue
        with _system_refusal_named(option, given):
            _check_output(option, given, readable, seen)
        if option in figures:
            check_figure(option, given)


def _check_output(option: str, given: str | os.PathLike[str], readable: list[tuple[Path, Path]],
                  seen: dict[Path, str]) -> None:
    """:func:`check_outputs` for one output; records it in ``seen`` (resolved path -> how it was given)."""
    target = _resolved(given)
    for original, source in readable:
        if _same_file(target, source):
            raise OutputPathError(f"{option} '{given}' is the input file '{original}'; writing it would destroy the "
                                  f"input: choose another name (nothing was run or written)")
    for path, other in seen.items():
        if _same_file(target, path):
            raise OutputPathError(f"{option} '{given}' is the same file as {other}; give each output its own name")
    _check_writable(option, target)
    seen[target] = f"{option} '{given}'"


def file_states(folder: str | os.PathLike[str]) -> dict[Path, tuple[int, int, int]]:
    """(inode, mtime in ns, size in bytes) of every file under ``folder``; empty if it does not exist. With
    :func:`written_since`, what a report writer wrote, so that the command line can name every file."""
    root = Path(folder)
    if not root.is_dir():
        return {}
    states = {}
    for path in root.rglob("*"):
        if path.is_file():
            info = path.stat()
            states[path] = (info.st_ino, info.st_mtime_ns, info.st_size)
    return states


def written_since(folder: str | os.PathLike[str], before: dict[Path, tuple[int, int, int]]) -> list[Path]:
    """The files under ``folder`` created or replaced since ``before`` (:func:`file_states`), sorted."""
    return sorted(path for path, state in file_states(folder).items() if before.get(path) != state)
