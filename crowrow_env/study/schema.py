"""The JSON Schema of ``leaderboard.json`` (:data:`LEADERBOARD_SCHEMA`, draft 2020-12).

Every statistic is a :class:`~crowrow_env.study.stats.Summary` in its JSON form
``{"statistic", "value", "ci95": [lo, hi] | null, "n"}`` (``p_value`` beside a paired
success difference); every metric has it per phase, ``{"whole": ..., "steady": ... |
null}`` (null where the metric has no steady-phase value).
"""

from __future__ import annotations

from typing import Any

from crowrow_env.study.metric_sets import METRIC_SETS
from crowrow_env.study.runner import MISCALIBRATE_MODES
from crowrow_env.study.standings import METRIC_KEYS

#: The ``schema`` field of every leaderboard JSON this code writes.
SCHEMA_ID = "crowrow.leaderboard/2"

_NUM = {"type": ["number", "null"]}
_INTERVAL = {"oneOf": [{"type": "null"},
                       {"type": "array", "items": {"type": "number"},
                        "minItems": 2, "maxItems": 2}]}
SUMMARY = {"type": "object", "required": ["statistic", "value", "ci95", "n"],
           "properties": {"statistic": {"enum": ["iqm", "rate", "ratio", "mean", "mean_difference",
                                                 "rate_difference",
                                                 "probability_of_improvement"]},
                          "value": _NUM, "ci95": _INTERVAL,
                          "n": {"type": "integer", "minimum": 0},
                          "p_value": {"type": "number", "minimum": 0, "maximum": 1}},
           "additionalProperties": False}
_PHASED = {"type": "object", "required": ["whole", "steady"],
           "properties": {"whole": {"oneOf": [{"type": "null"}, SUMMARY]},
                          "steady": {"oneOf": [{"type": "null"}, SUMMARY]}},
           "additionalProperties": False}
# one metric set's statistics, whichever set the track names (metric_sets.METRIC_SETS)
_METRIC_STATS = {"anyOf": [{"type": "object", "required": list(ms.keys),
                            "properties": {k: _PHASED for k in ms.keys},
                            "additionalProperties": False} for ms in METRIC_SETS.values()]}
_IMPROVEMENT = {"anyOf": [{"type": "object", "required": list(ms.improvement),
                           "properties": {k: _PHASED for k in ms.improvement}}
                          for ms in METRIC_SETS.values()]}
_EPISODE_METRICS = {"anyOf": [{"type": "object", "required": list(ms.keys),
                               "additionalProperties": _NUM} for ms in METRIC_SETS.values()]}
_VS = {"paired_vs_reference": {"oneOf": [{"type": "null"}, _METRIC_STATS]},
       "improvement_vs_reference": {"oneOf": [{"type": "null"}, _IMPROVEMENT]}}
_RANK = {"rank": {"type": "integer", "minimum": 1},
         "tied_with": {"type": ["string", "null"]}, "why": {"type": "string"}}
_POLICY = {
    "type": "object",
    "required": ["spec", "rank", "tied_with", "why", "in_distribution", "n_runs",
                 "n_fields", "n_episodes", "metrics", "paired_vs_reference",
                 "improvement_vs_reference", "episodes"],
    "properties": {
        "spec": {"type": "string"}, **_RANK,
        "in_distribution": {"type": ["boolean", "null"]},
        "n_runs": {"type": "integer", "minimum": 0},
        "n_fields": {"type": "integer", "minimum": 0},
        "n_episodes": {"type": "integer", "minimum": 0},
        "metrics": _METRIC_STATS, **_VS,
        "episodes": {"type": "array", "items": {
            "type": "object", "required": ["run", "seed", "cpu_s", "metrics"],
            "properties": {"run": {"type": "integer", "minimum": 0},
                           "seed": {"type": "integer"},
                           "cpu_s": {"type": "number", "minimum": 0},
                           "metrics": _EPISODE_METRICS}}}}}
_SCENARIO = {
    "type": "object",
    "required": ["seeds", "v_d", "duration", "miscalibration", "n_fields", "ranking",
                 "policies"],
    "properties": {
        "seeds": {"type": "array", "items": {"type": "integer"}, "minItems": 1},
        "v_d": {"type": "number"}, "duration": {"type": "number"},
        "miscalibration": {"type": "number", "minimum": 0, "maximum": 1},
        "n_fields": {"type": "integer", "minimum": 1},
        "ranking": {"type": "array", "items": {"type": "string"}},
        "policies": {"type": "object", "additionalProperties": _POLICY}}}
_AGGREGATE = {"oneOf": [{"type": "null"}, {
    "type": "object", "required": ["scenarios", "n_episodes", "metrics", *_VS],
    "properties": {"scenarios": {"type": "array", "items": {"type": "string"}},
                   "n_episodes": {"type": "integer", "minimum": 0},
                   "metrics": _METRIC_STATS, **_VS}}]}
_RUN = {"type": "object",
        "required": ["spec", "checkpoint", "sha256", "trained_on", "selection_seeds",
                     "selection_rule", "config_hash", "commit"],
        "properties": {"spec": {"type": "string"},
                       "checkpoint": {"type": ["string", "null"]},
                       "sha256": {"type": ["string", "null"], "pattern": "^[0-9a-f]{64}$"},
                       "trained_on": {"oneOf": [{"type": "null"}, {
                           "type": "array", "items": {"type": "string"}}]}}}
_STR_OR_NULL = {"type": ["string", "null"]}
#: JSON Schema of ``leaderboard.json``: how it was made (statistics, provenance with
#: the commit, package versions and commit-independent inputs), the policies with their
#: runs and checkpoints, and per track its cells, aggregates and overall ranking.
LEADERBOARD_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "type": "object",
    "required": ["schema", "quick", "miscalibrate", "seed_block", "n_seeds", "workers",
                 "episodes", "elapsed_s", "episode_cpu_s", "ranking_rule", "statistics",
                 "metrics", "provenance", "policies", "tracks", "errors"],
    "properties": {
        "schema": {"const": SCHEMA_ID},
        "quick": {"type": "boolean"},
        "miscalibrate": {"enum": list(MISCALIBRATE_MODES)},
        "seed_block": {"const": "test"},
        "n_seeds": {"type": "integer", "minimum": 1},
        "backend": {"enum": ["local", "ray"]},
        "workers": {"type": "integer", "minimum": 1},
        "episodes": {"type": "integer", "minimum": 0},
        "resumed_episodes": {"type": "integer", "minimum": 0},
        "reference_cache": {"oneOf": [{"type": "null"}, {
            "type": "object", "required": ["dir", "code_fingerprint", "hits", "stored"],
            "properties": {"dir": {"type": "string"},
                           "code_fingerprint": {"type": "string", "pattern": "^[0-9a-f]{64}$"},
                           "hits": {"type": "integer", "minimum": 0},
                           "stored": {"type": "integer", "minimum": 0}}}]},
        "elapsed_s": {"type": "number", "minimum": 0},
        "episode_cpu_s": {"type": "number", "minimum": 0},
        "ranking_rule": {"type": "string"},
        "statistics": {"type": "object", "required": ["confidence", "n_resamples"]},
        "metrics": {"type": "array", "items": {
            "type": "object", "required": ["key", "label", "unit", "better"],
            "properties": {"key": {"enum": list(METRIC_KEYS)}, "label": {"type": "string"},
                           "unit": {"type": "string"},
                           "better": {"enum": ["lower", "higher"]}}}},
        "provenance": {
            "type": "object",
            "required": ["commit", "dirty", "versions", "config_hash", "inputs"],
            "properties": {
                "commit": _STR_OR_NULL, "dirty": {"type": ["boolean", "null"]},
                "config_hash": {"type": "string", "pattern": "^[0-9a-f]{64}$"},
                "versions": {"type": "object",
                             "required": ["python", "gymnasium", "pybullet",
                                          "stable-baselines3", "torch"],
                             "additionalProperties": _STR_OR_NULL},
                "inputs": {"type": "object",
                           "required": ["config_hash", "quick", "miscalibrate", "cells"]}}},
        "policies": {"type": "object", "additionalProperties": {
            "type": "object", "required": ["spec", "n_runs", "runs", "trained_on"],
            "properties": {"spec": {"type": "string"},
                           "n_runs": {"type": "integer", "minimum": 1},
                           "runs": {"type": "array", "items": _RUN, "minItems": 1},
                           "trained_on": {"oneOf": [{"type": "null"}, {
                               "type": "array", "items": {"type": "string"}}]}}}},
        "tracks": {"type": "object", "additionalProperties": {
            "type": "object",
            "required": ["description", "env_kwargs", "reference", "scenarios",
                         "aggregate", "overall"],
            "properties": {
                "description": {"type": "string"}, "env_kwargs": {"type": "object"},
                "reference": {"type": "string"},
                # a track of another metric set than ``row`` names it, its rule and metrics
                "metric_set": {"enum": list(METRIC_SETS)}, "ranking_rule": {"type": "string"},
                "metrics": {"type": "array", "items": {
                    "type": "object", "required": ["key", "label", "unit", "better"]}},
                "scenarios": {"type": "object", "additionalProperties": _SCENARIO},
                "aggregate": {"type": "object", "required": ["all", "held_out"],
                              "properties": {
                                  "all": {"type": "object", "additionalProperties": _AGGREGATE},
                                  "held_out": {"type": "object",
                                               "additionalProperties": _AGGREGATE}}},
                "overall": {"type": "array", "items": {
                    "type": "object",
                    "required": ["policy", "rank", "tied_with", "why", "mean_rank",
                                 "success", "success_ci95"],
                    "properties": {"policy": {"type": "string"}, **_RANK,
                                   "mean_rank": {"type": "number"}, "success": _NUM,
                                   "success_ci95": _INTERVAL}}}}}},
        "added": {"type": "object", "required": ["spec", "against", "reused", "reason"]},
        "incomplete": {"type": "boolean"},
        "missing": {"type": "array", "items": {
            "type": "object", "required": ["track", "scenario", "spec", "seed"]}},
        "errors": {"type": "array", "items": {
            "type": "object", "required": ["track", "scenario", "spec", "seed", "error"],
            "properties": {"track": {"type": "string"}, "scenario": {"type": "string"},
                           "spec": {"type": "string"}, "seed": {"type": "integer"},
                           "error": {"type": "string"}}}},
    },
}
