"""Campaigns: many independent tasks (closed-loop runs, simulations, fits, design solves) on dask.distributed.

A campaign file (docs/campaign.md) lists tasks, each with a stable key (:mod:`.tasks`); the
store (:mod:`.store`) holds one atomically written file per finished task, so an interrupted
campaign resumes where it stopped; :func:`run_campaign` (:mod:`.run`) runs the unfinished tasks
serially, on an in-process LocalCluster or on a running cluster, with the kernels of each worker
built once (:mod:`.cache`). ``sma-opt campaign RUN.json`` is the command line.

Importing this package imports neither dask nor CasADi nor ``mpc``: they load when a campaign runs.
"""

from sma_opt.campaign.cache import build_counts, worker_cached
from sma_opt.campaign.run import CampaignReport, execute, run_campaign
from sma_opt.campaign.spec import Campaign, campaign_from_dict, load_campaign
from sma_opt.campaign.store import ResultStore
from sma_opt.campaign.tasks import TASK_TYPES, CampaignError, Task, deterministic, task_from_dict

__all__ = ["TASK_TYPES", "Campaign", "CampaignError", "CampaignReport", "ResultStore", "Task", "build_counts",
           "campaign_from_dict", "deterministic", "execute", "load_campaign", "run_campaign", "task_from_dict",
           "worker_cached"]
