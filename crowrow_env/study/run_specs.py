"""The learned-policy spec forms: ``ckpt:PATH`` and ``package.module:Name[k]``.

* ``ckpt:PATH/TO/final.zip``: a checkpoint written by ``crowrow train``, through
  ``agents.run_set:checkpoint_policy`` (the checkpoint is loaded when the spec is
  resolved, so a bad path fails before any episode);
* ``package.module:Name[k]``: run ``k`` (0-based) of the run set ``Name`` (a class with
  ``run(k)``, e.g. ``agents:PPOGeneralist[2]``);
* :func:`expand_runs`: a run set's spec as the specs of its runs (``run_specs()``);
* :func:`check_fits`: a policy's own check against the env's keywords (``check_fits``,
  e.g. a checkpoint trained on another observation type), before any env is built.

``agents`` is named by strings and imported at run time: the study never imports it.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from typing import Any

from crowrow_env.study.specs import resolve, resolve_import, spec_prefix

#: ``Name[k]``: run k of a run set.
RUN_SUFFIX = re.compile(r"^(?P<base>.+)\[(?P<k>[^\[\]]*)\]$")
#: The prefix of a checkpoint path spec.
CKPT_PREFIX = "ckpt:"


@spec_prefix("ckpt")
def checkpoint(path: str) -> Any:
    """The policy of ``ckpt:PATH`` (``agents.run_set.checkpoint_policy(PATH)``)."""
    path = path.strip()
    if not path:
        raise ValueError("policy spec 'ckpt:': needs a path, e.g. "
                         "ckpt:runs/ppo_generalist/0/final.zip")
    return resolve_import("agents.run_set:checkpoint_policy")(path)


def resolve_run(spec: str) -> Any:
    """The policy of ``package.module:Name[k]``: ``Name.run(k)``; ValueError naming
    the spec for an index that is not an integer >= 0 or a ``Name`` without runs."""
    m = RUN_SUFFIX.match(spec)
    if m is None:
        raise ValueError(f"policy spec {spec!r}: not of the form 'package.module:Name[k]'")
    base, k = m.group("base"), m.group("k")
    if not k.isdigit():
        raise ValueError(f"policy spec {spec!r}: a run index is an integer >= 0, got {k!r}")
    obj = resolve(base)
    if not callable(getattr(obj, "run", None)):
        raise ValueError(f"policy spec {spec!r}: {base!r} is not a run set (no run(k))")
    return obj.run(int(k))


def expand_runs(spec: str) -> list[str]:
    """The specs of every run of ``spec``: a run set's ``run_specs()``; the spec itself
    for anything else (one run)."""
    if spec.startswith(CKPT_PREFIX) or RUN_SUFFIX.match(spec):
        return [spec]
    specs = getattr(resolve(spec), "run_specs", None)
    return list(specs()) if callable(specs) else [spec]


def expand_specs(specs: Sequence[str]) -> list[str]:
    """The command line's specs as run: a path ending in ``.zip`` is ``ckpt:PATH``, a
    run set is every one of its runs (:func:`expand_runs`). A spec that does not resolve
    is kept as given, for the study's own check to report before any episode."""
    out: list[str] = []
    for s in specs:
        s = CKPT_PREFIX + s if s.endswith(".zip") and not s.startswith(CKPT_PREFIX) \
            and ":" not in s.partition("/")[0] else s
        try:
            out.extend(expand_runs(s))
        except ValueError:
            out.append(s)
    return out


def check_fits(spec: str, env_kwargs: dict[str, Any]) -> None:
    """ValueError if the policy of ``spec`` says it cannot run on ``CropRow`` with
    ``env_kwargs`` (its ``check_fits(env_kwargs)``); nothing for a policy without that
    check. No env is built."""
    check = getattr(resolve(spec), "check_fits", None)
    if callable(check):
        check(env_kwargs)
