"""Campaign files: a name and a list of task entries, each optionally swept over field values.

The format is in docs/campaign.md. In short::

    {"name": "population-pid",
     "tasks": [{"type": "closed_loop", "system": "single_spring", "seed": 2, "gains": [1e4, 1e5, 0],
                "sweep": {"wire": {"range": [0, 40]}}}]}

An entry's ``sweep`` maps field names (``settings.sma_stress_limit`` reaches into an object field) to
a list of values, ``{"range": [start, stop]}`` or ``{"range": [start, stop, step]}`` (integers,
stop excluded) or ``{"linspace": [first, last, count]}``; the entry becomes one task per
combination (the cartesian product, in order). Everything is validated when the file is loaded:
an unknown task type or field, a value out of range, a missing set, preset or log file, or two
equal tasks raise :class:`~sma_opt.campaign.tasks.CampaignError` naming the entry, before any
task runs.
"""

from __future__ import annotations

import copy
import itertools
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sma_opt.campaign.tasks import TASK_TYPES, CampaignError, Task, task_from_dict
from sma_opt.jsonfile import read_json

#: Top-level fields of a campaign file.
CAMPAIGN_FIELDS = ("name", "description", "tasks")
#: Largest number of tasks one file may expand to.
MAX_TASKS = 1_000_000


@dataclass(frozen=True)
class Campaign:
    """A named list of tasks with distinct keys.

    Attributes
    ----------
    name : str
        The campaign's name (the store records it).
    tasks : tuple of Task
        In the file's order (sweeps expanded).
    description : str
        Free text.
    """

    name: str
    tasks: tuple[Task, ...]
    description: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise CampaignError(f"campaign name must be a non-empty string, got {self.name!r}")
        seen: dict[str, int] = {}
        for i, task in enumerate(self.tasks):
            if not isinstance(task, Task):
                raise CampaignError(f"campaign '{self.name}': task {i} is a {type(task).__name__}, not a Task")
            if task.key in seen:
                raise CampaignError(f"campaign '{self.name}': tasks {seen[task.key]} and {i} are the same task "
                                    f"({task.label}, key {task.key})")
            seen[task.key] = i

    def to_dict(self) -> dict[str, Any]:
        """The expanded campaign as a campaign file (no sweeps)."""
        return {"name": self.name, "description": self.description, "tasks": [t.to_dict() for t in self.tasks]}

    def check(self) -> None:
        """Resolve every task's references (:meth:`Task.check`), naming the first that fails."""
        for i, task in enumerate(self.tasks):
            try:
                task.check()
            except CampaignError as exc:
                raise CampaignError(f"campaign '{self.name}': task {i} ({task.label}): {exc}") from None


def _sweep_values(field_name: str, spec: Any, origin: str) -> list[Any]:
    if isinstance(spec, list):
        if not spec:
            raise CampaignError(f"{origin}: sweep of '{field_name}' is an empty list")
        return spec
    if isinstance(spec, dict) and len(spec) == 1:
        (kind, args), = spec.items()
        if kind == "range" and isinstance(args, list) and 2 <= len(args) <= 3 and all(
                isinstance(a, int) and not isinstance(a, bool) for a in args):
            values = list(range(*args))
            if values:
                return values
        if kind == "linspace" and isinstance(args, list) and len(args) == 3 and isinstance(args[2], int) \
                and args[2] >= 1 and all(isinstance(a, (int, float)) for a in args[:2]):
            return [float(v) for v in np.linspace(args[0], args[1], args[2])]
    raise CampaignError(f"{origin}: sweep of '{field_name}' must be a non-empty list, {{\"range\": [start, stop(, step)]}} "
                        f"(integers, non-empty) or {{\"linspace\": [first, last, count]}}, got {spec!r}")


def _set_field(entry: dict[str, Any], dotted: str, value: Any, origin: str) -> None:
    *parents, last = dotted.split(".")
    target = entry
    for name in parents:
        target = target.setdefault(name, {})
        if not isinstance(target, dict):
            raise CampaignError(f"{origin}: sweep field '{dotted}': '{name}' is not an object field")
    target[last] = value


def _resolve_paths(entry: dict[str, Any], base: Path | None) -> dict[str, Any]:
    """Relative paths of the task type's path fields, taken from the campaign file's folder ``base``."""
    cls = TASK_TYPES.get(entry.get("type"))
    if base is None or cls is None:
        return entry

    def resolve(value: Any, always: bool) -> Any:
        if not isinstance(value, str) or not value or Path(value).is_absolute():
            return value
        if always or (base / value).exists() or value.endswith(".json"):
            return str((base / value).resolve())
        return value  # a built-in name

    for names, always in ((cls.path_fields, True), (cls.name_or_path_fields, False)):
        for name in names:
            if name in entry:
                value = entry[name]
                entry[name] = [resolve(v, always) for v in value] if isinstance(value, list) else resolve(value, always)
    return entry


def expand_entry(entry: dict[str, Any], origin: str, base: Path | None = None, check: bool = True) -> list[Task]:
    """The tasks of one campaign-file entry (its sweep expanded); ``base``: folder for relative paths; ``check``:
    also resolve each task's references (:meth:`Task.check`)."""
    if not isinstance(entry, dict):
        raise CampaignError(f"{origin}: a task entry is an object with a 'type', got {entry!r}")
    sweep = entry.get("sweep", {})
    if not isinstance(sweep, dict):
        raise CampaignError(f"{origin}: 'sweep' must be an object of field -> values, got {sweep!r}")
    plain = {k: v for k, v in entry.items() if k != "sweep"}
    axes = [(name, _sweep_values(name, spec, origin)) for name, spec in sweep.items()]
    count = int(np.prod([len(values) for _, values in axes])) if axes else 1
    if count > MAX_TASKS:
        raise CampaignError(f"{origin}: the sweep gives {count} tasks, more than {MAX_TASKS}")
    for name, _ in axes:
        if name.split(".")[0] in plain and "." not in name:
            raise CampaignError(f"{origin}: '{name}' is given both as a field and in the sweep")
    tasks = []
    for combination in itertools.product(*(values for _, values in axes)):
        data = copy.deepcopy(plain)
        for (name, _), value in zip(axes, combination):
            _set_field(data, name, value, origin)
        label = origin if not axes else f"{origin} (" + ", ".join(f"{n}={v!r}" for (n, _), v in zip(axes, combination)) + ")"
        task = task_from_dict(_resolve_paths(data, base), label)
        if check:
            try:
                task.check()
            except CampaignError as exc:
                raise CampaignError(f"{label}: {exc}") from None
        tasks.append(task)
    return tasks


def campaign_from_dict(data: Any, origin: str = "<campaign>", base: Path | None = None, check: bool = True) -> Campaign:
    """A campaign from its JSON object (validated; ``check``: also resolve every task's references)."""
    if not isinstance(data, dict):
        raise CampaignError(f"{origin}: a campaign is an object with 'name' and 'tasks'")
    for name in data:
        if name not in CAMPAIGN_FIELDS:
            raise CampaignError(f"{origin}: unknown field '{name}'; campaign fields: {', '.join(CAMPAIGN_FIELDS)}")
    if "tasks" not in data or not isinstance(data["tasks"], list) or not data["tasks"]:
        raise CampaignError(f"{origin}: 'tasks' must be a non-empty list of task entries")
    tasks: list[Task] = []
    for i, entry in enumerate(data["tasks"]):
        tasks += expand_entry(entry, f"{origin}: tasks[{i}]", base, check)
    description = data.get("description", "")
    if not isinstance(description, str):
        raise CampaignError(f"{origin}: 'description' must be a string")
    return Campaign(str(data.get("name", Path(origin).stem)), tuple(tasks), description)


def load_campaign(path: str | os.PathLike[str], check: bool = True) -> Campaign:
    """Read and validate a campaign file (relative paths in it are taken from its folder)."""
    path = Path(path)
    data = read_json(path, CampaignError, "campaign file")
    if isinstance(data, dict) and "name" not in data:
        data = {**data, "name": path.stem}
    return campaign_from_dict(data, str(path), path.resolve().parent, check)
