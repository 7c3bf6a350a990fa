"""What a sweep may call (the registry) and how large it may be (docs/decisions.md, Sweeps).

Apart from :mod:`quad_drake.analysis.sweep_spec` and :mod:`quad_drake.analysis.sweep` (which
import numpy) so that the ``quad-drake`` command can print the bounds in its ``--help`` text
without importing them. Every check raises :class:`SweepSpecError` with one line naming the field.
"""

from __future__ import annotations

import numbers
import re
from collections.abc import Callable
from typing import Any

from quad_drake.limits import WORKERS

DEFAULT_FUNCTION = "quad_drake.analysis.sweep_flight:sweep_flight"
REGISTERED_FUNCTIONS = (DEFAULT_FUNCTION, "quad_drake.analysis.ring_check:ring_flight",
                        "quad_drake.rendezvous.swarm:swarm_rendezvous",
                        "quad_drake.analysis.estimation:feedback_flight")
"""The functions a sweep spec may name: the flight of section 4.2.4's robustness studies (what
the repository's specs, studies, notebooks and benchmarks sweep), the stability envelope's
ring flight (``quad-drake envelope --nonlinear``, section 4.2.2), one kinematic rendezvous of
a random swarm (chapter 6, ``sweeps/rendezvous_swarms.toml``) and one mission flown on the
truth or on the estimate (chapter 7's report, ``report --chapter 7``). Any other needs
``allow_callable=True`` (``quad-drake sweep --allow-callable``)."""

MAX_WORKERS = int(WORKERS.hi)
"""Most worker processes (``workers``, ``--workers``; :data:`quad_drake.limits.WORKERS`)."""

SCHEDULER_ADDRESS = "tcp://host:port or host:port (port 1..65535)"
"""The Dask scheduler addresses accepted (``scheduler``, ``--scheduler``)."""
_ADDRESS = re.compile(r"(?:tcp://)?(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9](?:[A-Za-z0-9.-]*[A-Za-z0-9])?):([0-9]{1,5})")


class SweepSpecError(ValueError):
    """Bad sweep input (a spec, an option); the message is one line naming the offending field."""


def function_name(function: str | Callable) -> str:
    """``"module:function"`` of a function's path or of a callable (its module and qualified name)."""
    if isinstance(function, str):
        return function
    module, qualname = getattr(function, "__module__", None), getattr(function, "__qualname__", None)
    return f"{module}:{qualname}" if module and qualname else repr(function)


def check_function(function: str | Callable, allow_callable: bool = False) -> str:
    """The function's name if it is registered or ``allow_callable``; refused before any import."""
    name = function_name(function)
    if name not in REGISTERED_FUNCTIONS and not allow_callable:
        raise SweepSpecError(f"function: {name!r} is not a registered sweep function (registered: "
                             f"{', '.join(REGISTERED_FUNCTIONS)}; your own needs allow_callable=True, "
                             "or --allow-callable)")
    return name


def check_workers(workers: Any) -> int:
    """A worker count, an integer 1..:data:`MAX_WORKERS`."""
    if not is_int(workers) or not 1 <= workers <= MAX_WORKERS:
        raise SweepSpecError(f"workers: expected an integer 1..{MAX_WORKERS}, got {workers!r}")
    return int(workers)


def check_scheduler(address: Any) -> str:
    """A Dask scheduler address (:data:`SCHEDULER_ADDRESS`; the host a name, IPv4 or [IPv6])."""
    match = _ADDRESS.fullmatch(address) if isinstance(address, str) else None
    if match is None or not 1 <= int(match.group(2)) <= 65535:
        raise SweepSpecError(f"scheduler: expected an address {SCHEDULER_ADDRESS}, got {address!r}")
    return address


def is_int(value: Any) -> bool:
    """An integer (numpy's too), not a boolean."""
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)
