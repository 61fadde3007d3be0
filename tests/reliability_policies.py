"""Test policies of tests/study/test_reliability.py, named by spec
(``tests.reliability_policies:NAME``): policies that hang, exit, interrupt, kill their
worker or ignore alarms. Imports nothing heavy, so that a worker imports it at once."""

from __future__ import annotations

import multiprocessing
import os
import signal
import time

#: Set: the policy ``hangs_if_told`` never returns from its construction.
HANG_ENV = "CROWROW_TEST_HANG"


def hangs_if_told(env, **kwargs):  # noqa: ANN001, ANN201
    """UVC, except that with $CROWROW_TEST_HANG set it never returns."""
    if os.environ.get(HANG_ENV):
        time.sleep(3600)
    from baselines import UVC

    return UVC.from_env(env, **kwargs)


def slow_uvc(env, **kwargs):  # noqa: ANN001, ANN201
    """UVC, built after 3 s (so that it is still running when a neighbour dies)."""
    time.sleep(3.0)
    from baselines import UVC

    return UVC.from_env(env, **kwargs)


def exits(env, **kwargs):  # noqa: ANN001, ANN201
    raise SystemExit(3)


def interrupts(env, **kwargs):  # noqa: ANN001, ANN201
    raise KeyboardInterrupt


def kills_its_worker(env, **kwargs):  # noqa: ANN001, ANN201
    """SIGKILL to its own process, as the OOM killer would (in a pool worker only)."""
    if multiprocessing.parent_process() is None:
        raise RuntimeError("kills_its_worker runs in a pool worker only")
    os.kill(os.getpid(), signal.SIGKILL)


class _Sleeper:
    def __init__(self, mask_alarm: bool) -> None:
        self.mask_alarm = mask_alarm

    def predict(self, obs, state=None, episode_start=None, deterministic=True):  # noqa: ANN001, ANN201
        if self.mask_alarm:  # a policy stuck where no signal reaches it
            signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGALRM})
        time.sleep(3600)


def sleeps_in_predict(env, **kwargs):  # noqa: ANN001, ANN201
    return _Sleeper(False)


def sleeps_deaf_to_alarms(env, **kwargs):  # noqa: ANN001, ANN201
    if multiprocessing.parent_process() is None:
        raise RuntimeError("sleeps_deaf_to_alarms runs in a pool worker only")
    return _Sleeper(True)
