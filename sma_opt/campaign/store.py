"""The campaign store: one JSON file per finished task, written atomically as each completes.

Layout of a store folder::

    campaign.json         the expanded campaign (its tasks, no sweeps), rewritten at every run
    results/<key>.json    one per finished task: key, label, task, result, elapsed_s, started, finished, worker
    errors/<key>.json     one per task whose last attempt failed: key, label, task, error, traceback

Every file is written to a temporary file beside it and renamed (:mod:`sma_opt.atomic`), so a
store never holds half a result, whatever kills the run. A task is finished when its result file
exists; a rerun skips finished tasks and retries failed ones (a success removes the error file).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from sma_opt.atomic import write_json_atomic
from sma_opt.campaign.tasks import CampaignError


class ResultStore:
    """A campaign's results folder (created when first written).

    Parameters
    ----------
    root : path
        The store's folder.
    """

    def __init__(self, root: str | os.PathLike[str]) -> None:
        self.root = Path(root)

    @property
    def results_dir(self) -> Path:
        return self.root / "results"

    @property
    def errors_dir(self) -> Path:
        return self.root / "errors"

    @staticmethod
    def _name(key: str) -> str:
        if not key or any(c in key for c in "/\\\0") or key.startswith("."):
            raise CampaignError(f"task key {key!r} cannot name a file (no slashes, no leading dot)")
        return f"{key}.json"

    def finished(self) -> set[str]:
        """Keys of the finished tasks (those with a result file)."""
        if not self.results_dir.is_dir():
            return set()
        return {p.stem for p in self.results_dir.glob("*.json")}

    def failed(self) -> set[str]:
        """Keys of the tasks whose last attempt failed (and that have not finished since)."""
        if not self.errors_dir.is_dir():
            return set()
        return {p.stem for p in self.errors_dir.glob("*.json")} - self.finished()

    def write_campaign(self, campaign: dict[str, Any]) -> Path:
        """Record the (expanded) campaign that writes into this store."""
        return write_json_atomic(campaign, self.root / "campaign.json")

    def write_result(self, record: dict[str, Any]) -> Path:
        """Write a finished task's record (atomically) and drop an error left by an earlier attempt."""
        path = write_json_atomic(record, self.results_dir / self._name(record["key"]))
        (self.errors_dir / self._name(record["key"])).unlink(missing_ok=True)
        return path

    def write_error(self, record: dict[str, Any]) -> Path:
        """Write a failed attempt's record (atomically)."""
        return write_json_atomic(record, self.errors_dir / self._name(record["key"]))

    def result(self, key: str) -> dict[str, Any]:
        """The record of finished task ``key``."""
        path = self.results_dir / self._name(key)
        try:
            return json.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise CampaignError(f"task {key} has no result in the store {self.root}") from None

    def error(self, key: str) -> dict[str, Any]:
        """The record of the last failed attempt of task ``key``."""
        path = self.errors_dir / self._name(key)
        try:
            return json.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise CampaignError(f"task {key} has no error in the store {self.root}") from None

    def results(self) -> dict[str, dict[str, Any]]:
        """Every finished task's record, by key."""
        return {key: self.result(key) for key in sorted(self.finished())}
