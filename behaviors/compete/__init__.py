"""Competitions at scale: the course's events (`events/*.yaml`) run over many worlds, seeds and
sweep points, locally or on a Ray cluster, into a resumable results table.

* `rules`: the events as data (`load_event`): their rules, success criteria and score terms.
* `scoring`: one run's metrics and score from its summary (`score_run`).
* `batch`: plan (check everything first) and run a batch; `outcome()` of a result.
* `episode`: one episode, as a worker runs it (`run_episode`), and its identity (`Episode`).
* `engines`: the local process pool and the Ray engine.
* `table`: the output folder: `batch.json`, `results.jsonl` (crash-safe appends), `episodes/`.
* `progress`: the terminal progress line.
* `report`: the report of batch folders (`botlab report`): leaderboard, plots, failures.
* `bench`: `botlab bench compete`, the batch's throughput with 1 and 2 workers.

The commands (`botlab compete`, `botlab report`) are `behaviors.cli.compete`; docs/compete.md is
the how-to.
"""

from .batch import Plan, PlanError, outcome, parse_seeds, parse_sweep, plan_batch, run_batch
from .episode import Episode, run_episode
from .engines import LocalPool, RayEngine, make_engine
from .table import ResultsTable, read_results

__all__ = ["Episode", "LocalPool", "Plan", "PlanError", "RayEngine", "ResultsTable", "make_engine", "outcome",
           "parse_seeds", "parse_sweep", "plan_batch", "read_results", "run_batch", "run_episode"]
