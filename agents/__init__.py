"""Stable-Baselines3 agents for crowrow (imports ``crowrow_env`` and ``baselines``).

Not written yet: the agents issue follows the env, perception and study issues. A
trained agent will be exposed as a policy spec (``"agents.<module>:<factory>"``) that
:mod:`crowrow_env.study.evaluation` resolves like the analytic baselines.
"""
