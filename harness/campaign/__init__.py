"""Campaigns: configurations x seeds -> rows, on any executor, resumable.

A configuration (harness.scenarios.Configuration) is a scenario with one point of the sweep
grid; every configuration runs on the same seeds, so seed i is the same weather for all of them
(comparisons are paired). A row is a pure function of (configuration, seed); the executor
(harness.parallel) only schedules chunks of seeds. Rows reach disk as chunks finish; a resume
reads which (config_hash, seed) pairs are there.

    configs = configurations(["mpc-wind"], sweeps=[parse_sweep("steps=51,100")], sim="analytic")
    with open_executor(workers=2) as executor:
        result = run_campaign(configs, range(200), directory=path, executor=executor)
    result.rows      # pyarrow.Table of the requested (configuration, seed) rows
    result.summary   # harness.stats.summarize(...): medians, rates, paired comparisons, CIs

One idea a module, each importing only those above it:
  directory  default_directory: recordings/campaigns/<what was asked>
  rows       what a worker computes: run_chunk, episode and error rows, the column names
  version    which code wrote a row: package version, source hash, git commit
  manifest   campaign.json, read back field by field
  lock       one campaign per directory, taken before anything in it is touched
  dataset    the directory: PartWriter, read_rows (part names and duplicates checked),
             requested_rows, prepare_directory (configurations and code versions compared)
  progress   Progress, on stderr
  chunks     how a configuration's seeds are cut into chunks, and which re-run a seed on a
             fresh controller
  size       what a campaign may ask for (MAX_EPISODES, check_size, check_budgets), without
             pyarrow: a suite or a command line is checked before Parquet is imported
  schedule   run_campaign (and run_campaigns: several at once on one executor): chunks to
             the executor, a dead worker's retry, CampaignResult
  recording  campaign.rrd (imports rerun; not imported here, so a campaign needs no viewer)

The command, `python -m harness campaign`, is harness.commands.campaign.
"""

import importlib

from harness.campaign.chunks import MAX_CHUNK, REPLAY_EVERY, chunk_size, chunk_sizes
from harness.campaign.directory import CAMPAIGNS_DIR, default_directory
from harness.campaign.progress import Progress
from harness.seeds import MAX_SEED

# The rest loads on first use (PEP 562): dataset and schedule import pyarrow, rows the whole
# episode (MuJoCo, CVXPY, numba, SciPy: ~1.5 s).
_LAZY = {
    **dict.fromkeys(("CODE_COLUMN", "FLUSH_ROWS", "FLUSH_SECONDS", "LOCK", "MANIFEST",
                     "RECORDING", "RESULTS", "SUMMARY", "Manifest", "PartWriter", "exclusive",
                     "prepare_directory", "read_rows", "requested_rows"), "dataset"),
    **dict.fromkeys(("ARRAYS", "DIVERGED_COLUMNS", "IDENTITY", "PATH", "REPLAYED",
                     "SUCCESS_RADIUS", "episode_row", "error_row", "is_timing",
                     "run_chunk"), "rows"),
    **dict.fromkeys(("CampaignResult", "Interrupted", "Job", "run_campaign", "run_campaigns"),
                    "schedule"),
    **dict.fromkeys(("MAX_EPISODES", "check_budgets", "check_size"), "size"),
}


def __getattr__(name: str):
    if name not in _LAZY:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{_LAZY[name]}"), name)
    globals()[name] = value  # once: later lookups are plain attributes
    return value


__all__ = [
    "ARRAYS", "CAMPAIGNS_DIR", "CODE_COLUMN", "DIVERGED_COLUMNS", "FLUSH_ROWS", "FLUSH_SECONDS",
    "IDENTITY", "LOCK", "MANIFEST", "MAX_CHUNK", "MAX_EPISODES", "MAX_SEED", "PATH",
    "RECORDING", "REPLAYED", "REPLAY_EVERY", "RESULTS", "SUCCESS_RADIUS", "SUMMARY",
    "CampaignResult", "Interrupted", "Job", "Manifest", "PartWriter", "Progress", "check_budgets",
    "check_size", "chunk_size", "chunk_sizes", "default_directory", "episode_row", "error_row",
    "exclusive", "is_timing", "prepare_directory", "read_rows", "requested_rows",
    "run_campaign", "run_campaigns", "run_chunk",
]
