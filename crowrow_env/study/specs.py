"""Policy specs: from a string to a policy built on an env's fair handle.

A spec names a policy at run time, so the harness knows no policy by name:

* ``package.module:Name`` (``Name`` may be dotted), imported with importlib;
* ``PREFIX:REST`` for a prefix registered in :data:`SPEC_PREFIXES` (with
  :func:`spec_prefix`): the prefix's resolver gets ``REST``. A new spec form (a
  checkpoint path, say) is one registered function; a module named like a registered
  prefix is shadowed by it.

What a spec may name (:func:`check_policy`, checked before any episode runs):

* a class or object with ``from_env(handle, **kwargs)`` (the baselines, the learned
  agents, the pixels pipeline);
* a built policy: an object (not a class) with ``predict``;
* a factory: a Python function (or an object with a Python ``__call__``) whose
  signature takes the env's handle as its one positional argument, returning a policy.

Anything else is refused with a ValueError naming the spec: a float (``numpy:pi``), a
class without ``from_env``, and the interpreter's builtins (``os:system``,
``builtins:exec``, ``builtins:input``), whose signature is not a factory's. A module
that raises at import gives one ValueError naming the spec and the exception.

:func:`make_policy` builds the policy for an env: ``from_env`` and factories get the
env's :class:`~crowrow_env.handle.PolicyHandle` (the nominal camera of the current
episode, dt, v_d, the spaces, the scenario's name, the crops' nominal height and the
image size), never the env. :func:`policy_action` checks what ``predict`` returned.
"""

from __future__ import annotations

import functools
import inspect
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from crowrow_env.handle import PolicyHandle
from crowrow_env.study.timeouts import import_module

#: Resolvers of the prefixed spec forms, ``PREFIX:REST`` -> ``SPEC_PREFIXES[PREFIX](REST)``.
SPEC_PREFIXES: dict[str, Callable[[str], Any]] = {}


def spec_prefix(prefix: str) -> Callable[[Callable[[str], Any]], Callable[[str], Any]]:
    """Register the decorated ``resolver(rest) -> object`` for specs ``prefix:rest``."""
    if not prefix.isidentifier():
        raise ValueError(f"a spec prefix must be an identifier, got {prefix!r}")

    def register(resolver: Callable[[str], Any]) -> Callable[[str], Any]:
        SPEC_PREFIXES[prefix] = resolver
        return resolver

    return register


def _fail(spec: str, why: str) -> ValueError:
    return ValueError(f"policy spec {spec!r}: {why}")


def resolve_import(spec: str) -> Any:
    """The object named by ``"package.module:Name"`` (``Name`` may be dotted)."""
    module_name, _, attr = spec.partition(":")
    if not module_name.strip() or not attr.strip() or any(not p for p in attr.split(".")):
        raise ValueError(f"policy spec {spec!r} must look like 'package.module:Name', with "
                         f"a module before the ':' and a name after it")
    try:
        # within --episode-timeout (crowrow_env.study.timeouts.set_import_timeout)
        obj: Any = import_module(module_name)
    except (ImportError, ValueError, TypeError) as exc:
        raise _fail(spec, f"cannot import {module_name!r}: {exc}") from exc
    except (Exception, SystemExit) as exc:  # the module's own code raised at import
        raise _fail(spec, f"importing {module_name!r} raised {type(exc).__name__}: "
                          f"{exc}") from exc
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise _fail(spec, f"{module_name!r} has no {attr!r}")
        obj = getattr(obj, part)
    return obj


def resolve(spec: str) -> Any:
    """The object a spec names (module docstring), unchecked."""
    if not isinstance(spec, str) or ":" not in spec:
        raise ValueError(f"policy spec must look like 'package.module:Name', got {spec!r}")
    prefix, _, rest = spec.partition(":")
    if prefix in SPEC_PREFIXES:
        return SPEC_PREFIXES[prefix](rest)
    return resolve_import(spec)


def _is_python_callable(obj: Any) -> bool:
    """A function written in Python, a partial of one, or an object whose ``__call__``
    is (the interpreter's builtins are not)."""
    if isinstance(obj, functools.partial):
        return _is_python_callable(obj.func)
    if inspect.isfunction(obj) or inspect.ismethod(obj):
        return True
    call = inspect.getattr_static(type(obj), "__call__", None)
    return not isinstance(obj, type) and inspect.isfunction(call)


def check_policy(obj: Any, spec: str) -> Any:
    """``obj`` if a spec may name it (module docstring); ValueError naming ``spec``."""
    if callable(getattr(obj, "from_env", None)):
        return obj
    if isinstance(obj, type):
        raise _fail(spec, f"names the class {obj.__name__}, which has no from_env(env); a "
                          f"policy spec names a class with from_env or a factory(env)")
    if callable(getattr(obj, "predict", None)):
        return obj  # a built policy
    if callable(obj) and _is_python_callable(obj):
        try:
            inspect.signature(obj).bind(None)
        except (TypeError, ValueError):
            raise _fail(spec, f"names a callable whose signature {inspect.signature(obj)} "
                              f"does not take the env as its one positional argument "
                              f"(a factory(env, **kwargs))") from None
        return obj
    kind = "builtin callable" if inspect.isbuiltin(obj) else type(obj).__name__
    raise ValueError(f"policy spec {spec!r} names a {kind}, not a policy (a class with "
                     f"from_env(env), or a factory(env) returning an object with predict)")


def resolve_policy(spec: str) -> Any:
    """:func:`resolve` ``spec`` and :func:`check_policy` it."""
    return check_policy(resolve(spec), spec)


def make_policy(policy: str | Any, env: Any, **kwargs: Any) -> Any:
    """Build the policy for ``env`` (after its reset) from a spec, class, built policy
    or factory; ``from_env`` and factories get the env's fair handle."""
    name = policy if isinstance(policy, str) else getattr(policy, "__name__", repr(policy))
    obj = check_policy(resolve(policy) if isinstance(policy, str) else policy, name)
    if callable(getattr(obj, "from_env", None)):
        return obj.from_env(PolicyHandle.of(env), **kwargs)
    if callable(getattr(obj, "predict", None)):
        return obj  # an already built policy
    return obj(PolicyHandle.of(env), **kwargs)


def policy_action(result: Any, shape: tuple[int, ...], name: str) -> NDArray[np.float32]:
    """The action in what a policy's ``predict`` returned, of the env's action
    ``shape``: ValueError naming the policy and what came back instead of
    ``(action, state)`` with a real action of that shape."""
    if not isinstance(result, tuple) or len(result) != 2:
        what = "None" if result is None else f"a {type(result).__name__}"
        raise ValueError(f"policy {name}: predict returned {what}, not a pair (action, "
                         f"state)")
    action = result[0]
    if action is None:
        raise ValueError(f"policy {name}: predict returned no action (None), not an action "
                         f"of shape {shape}")
    arr = np.asarray(action)
    if arr.dtype.kind not in "fiub":
        raise ValueError(f"policy {name}: predict returned an action of dtype {arr.dtype}, "
                         f"not a real array of shape {shape}")
    if arr.size != int(np.prod(shape)):
        raise ValueError(f"policy {name}: predict returned an action of shape {arr.shape}, "
                         f"the env's action has shape {shape}")
    return arr.astype(np.float32).reshape(shape)
