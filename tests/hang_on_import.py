"""A policy module whose import never returns (tests/study/test_reliability.py,
``--episode-timeout``); not a test module."""

import time

time.sleep(3600)


def policy(env, **kwargs):  # noqa: ANN001, ANN201 - never reached
    raise AssertionError("imported")
