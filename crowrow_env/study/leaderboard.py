"""``crowrow leaderboard``: every policy on every scenario of every track, ranked.

The tracks, their scenarios and policy specs live in ``configs/leaderboard.yaml``
(:func:`~crowrow_env.study.config.load_config` validates it). Each (track, scenario,
policy) runs every run of the policy (a learned entry is a run set,
:mod:`crowrow_env.study.provenance`) on the first N seeds of the scenario's TEST block
(N = ``seeds``, 10 by default; the block nothing else reads, see
:class:`~crowrow_env.scenario.Seeds`); all the episodes run in parallel worker processes
(:mod:`crowrow_env.study.runner`). A checkpoint selected on seeds inside a test block is
refused before any episode runs. Under ``--out`` (default ``results/leaderboard/``) it
writes ``leaderboard.json`` (:data:`LEADERBOARD_SCHEMA`), ``leaderboard.md``,
``leaderboard.html`` and ``leaderboard.png`` (:mod:`crowrow_env.study.report`).

The statistics are those of :mod:`crowrow_env.study.stats` (IQM and probability of
improvement through rliable, Wilson and Newcombe intervals for rates), the table's
construction :mod:`crowrow_env.study.standings`, the ranking rule
:mod:`crowrow_env.study.ranking`. :func:`add_policy` (``crowrow leaderboard --add
SPEC``, :mod:`crowrow_env.study.leaderboard_add`) runs one more policy and ranks it
against the episodes of an earlier leaderboard JSON.
This module keeps the public names importable from one place.
"""

from __future__ import annotations

from crowrow_env.study.config import (
    DEFAULT_CONFIG,
    LeaderboardConfig,
    LeaderboardConfigError,
    Track,
    load_config,
    parse_config,
)
from crowrow_env.study.leaderboard_add import add_policy
from crowrow_env.study.leaderboard_run import (
    DEFAULT_AGAINST,
    plan_jobs,
    run_leaderboard,
    summarise,
)
from crowrow_env.study.ranking import RANKING_RULE
from crowrow_env.study.report import (
    LEADERBOARD_FILES,
    leaderboard_markdown,
    leaderboard_plot,
    write_outputs,
)
from crowrow_env.study.schema import LEADERBOARD_SCHEMA, SCHEMA_ID
from crowrow_env.study.standings import EPISODE_EXTRA, METRIC_KEYS, METRICS

__all__ = ["DEFAULT_AGAINST", "DEFAULT_CONFIG", "EPISODE_EXTRA", "LEADERBOARD_FILES",
           "LEADERBOARD_SCHEMA", "METRICS", "METRIC_KEYS", "RANKING_RULE", "SCHEMA_ID",
           "LeaderboardConfig", "LeaderboardConfigError", "Track", "add_policy",
           "leaderboard_markdown", "leaderboard_plot", "load_config", "parse_config",
           "plan_jobs", "run_leaderboard", "summarise", "write_outputs"]
