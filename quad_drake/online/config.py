"""What an on-line flight adds to the LQR loop's configuration (thesis sections 4.1, 4.3)."""

from __future__ import annotations

from dataclasses import dataclass

from quad_drake.limits import SENSING_RANGE
from quad_drake.online.generator import check_latency
from quad_drake.online.switch import SwitchConfig

CONTROLLERS = ("lqr", "mbpc", "combined")
"""``lqr``: one plan, tracked (Fig. 1.5); ``mbpc``: re-solved every tick (Fig. 1.6);
``combined``: re-planned when the update switch says so (Fig. 4.17)."""


@dataclass(frozen=True)
class OnlineConfig:
    """The outer loop of an MBPC or combined flight (docs/decisions.md, "On-line control")."""

    switch: SwitchConfig = SwitchConfig()
    """The combined controller's update switch."""
    latency_s: float | str | None = None
    """Computation time of a re-plan modelled as latency: None (instant), seconds, or
    ``"measured"`` (each solve's own wall time; not reproducible across runs)."""
    sensing_range_m: float | None = None
    """Obstacles are known only within this distance (m) of the vehicle; None: from their time on."""
    mbpc_period_s: float = 0.1
    """MBPC's re-solve period (s), section 4.1.5's 10 Hz."""
    tick_iterations: int = 20
    """MBPC: SNOPT major iterations a tick's solve may take (deterministic; output-space planner)."""
    budget_evaluations: int | None = None
    """MBPC: a tick's solve may take at most this many evaluations, else the last reference is kept."""
    budget_s: float | None = None
    """MBPC: a tick's wall-time budget (s; not reproducible); None: none."""
    min_horizon_s: float = 0.5
    """MBPC: below this much time left the last reference is flown (section 4.1.3, T < 0.5 s)."""
    arrival_reserve: float = 0.1
    """MBPC (output-space plans): the first plan arrives this fraction of the mission's duration
    early and every tick arrives when it does, so that the last feasible reference, flown when
    the late ticks fail, ends before the mission does (docs/decisions.md, "On-line control":
    iii-a's ticks fail from 13.3 s, its last feasible reference ended 0.35 m from the goal at
    25 s)."""
    rti: bool = True
    """Output-space re-plans by real-time iteration (``quad_drake.online.rti``, DAQP QP steps;
    docs/decisions.md, "On-line control"): MBPC's ticks without a SNOPT fallback (a failed tick
    flies the last feasible reference), the combined controller's re-plans with SNOPT as the
    fallback. False: every re-plan by SNOPT. Direct-method re-plans are SNOPT's either way."""

    def __post_init__(self):
        if self.sensing_range_m is not None:
            SENSING_RANGE.require(self.sensing_range_m, "sensing range")
        check_latency(self.latency_s)
        if not self.mbpc_period_s > 0:
            raise ValueError(f"MBPC period must be > 0 s, got {self.mbpc_period_s!r}")
        if self.tick_iterations < 1:
            raise ValueError(f"MBPC tick iterations must be >= 1, got {self.tick_iterations!r}")
        if self.budget_evaluations is not None and self.budget_evaluations < 1:
            raise ValueError(f"MBPC evaluation budget must be >= 1, got {self.budget_evaluations!r}")
        if not 0.0 <= self.arrival_reserve < 1.0:
            raise ValueError(f"MBPC arrival reserve must be a fraction in [0, 1), got {self.arrival_reserve!r}")
        if self.min_horizon_s < 0:
            raise ValueError(f"MBPC minimum horizon must be >= 0 s, got {self.min_horizon_s!r}")
