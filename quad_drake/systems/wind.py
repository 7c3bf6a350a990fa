"""Wind as kinematic drift (section 3.1.1; docs/conventions.md): a constant vector plus Gaussian gusts drawn from the Context."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common import RandomDistribution
from pydrake.symbolic import MakeVectorVariable, if_then_else, logical_and
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import (
    Adder,
    ConstantVectorSource,
    MatrixGain,
    Multiplexer,
    PassThrough,
    SymbolicVectorSystem,
)

from quad_drake.dynamics.compiled import output_map
from quad_drake.dynamics.scalar import is_symbolic
from quad_drake.systems.noise import noise_source
from quad_drake.systems.wind_spec import WindSpec


@dataclass(frozen=True)
class CalmShaft:
    """Region without wind: inside a vertical shaft below ground (mission iii).

    Points with ``z > ground_z`` (below ground, z down) within ``radius`` of the shaft axis
    through ``(x, y)`` feel no wind.
    """

    x: float
    """Shaft axis north coordinate (m)."""
    y: float
    """Shaft axis east coordinate (m)."""
    radius: float
    """Shaft radius (m)."""
    ground_z: float = 0.0
    """Ground level (m, z down)."""

    def contains(self, position):
        """Whether ``position`` (3, m) lies in the calm region: a bool, or a symbolic ``Formula``
        for a symbolic position (:func:`_calm_mask`)."""
        dx, dy = position[0] - self.x, position[1] - self.y
        below, within = position[2] > self.ground_z, dx * dx + dy * dy <= self.radius**2
        return logical_and(below, within) if is_symbolic(dx) else bool(below and within)


@dataclass(frozen=True)
class WindConfig(WindSpec):
    """Wind of a flight: a :class:`~quad_drake.systems.wind_spec.WindSpec` (constant, gusts),
    optionally calm inside a region."""

    calm: CalmShaft | None = None
    """Optional region without wind."""

    @property
    def steady_value(self) -> np.ndarray | None:
        """The wind (3, m/s) when it is one constant, the same in time and place (no gusts, no
        calm region; a swarm's vehicles then share one source), else None."""
        return None if self.gusty or self.calm is not None else np.asarray(self.constant, dtype=float)


class WindSource(Diagram):
    """Wind velocity at the vehicle (docs/conventions.md, Wind), built from Drake primitives.

    Input ``position`` (3, m); output ``wind`` (3, m/s) = ``constant + mean + std * n_k`` with
    ``n_k`` a Drake ``RandomSource`` standard normal vector redrawn every ``gust_period_s``
    (its draws are Context state: :func:`~quad_drake.systems.noise.randomize`). Inside a calm region the output is zero: a
    ``SymbolicVectorSystem`` of the position (with the one constant state of
    :mod:`quad_drake.dynamics.compiled`'s workaround). Without one the wind ignores the position.
    """

    def __init__(self, config: WindConfig = WindConfig()):
        super().__init__()
        self.config = config
        builder = DiagramBuilder()
        steady = np.asarray(config.constant, dtype=float)
        if config.gusty:
            steady = steady + np.asarray(config.gust_mean, dtype=float)
            noise = builder.AddNamedSystem(
                "gust_noise", noise_source(RandomDistribution.kGaussian, 3, config.gust_period_s))
            scale = builder.AddNamedSystem("gust_std", MatrixGain(np.diag(np.sqrt(config.gust_variance))))
            builder.Connect(noise.get_output_port(0), scale.get_input_port(0))
            total = builder.AddNamedSystem("add_steady", Adder(2, 3))
            builder.Connect(scale.get_output_port(0), total.get_input_port(0))
            steady_source = builder.AddNamedSystem("steady", ConstantVectorSource(steady))
            builder.Connect(steady_source.get_output_port(0), total.get_input_port(1))
            ambient = total.get_output_port(0)
        else:
            ambient = builder.AddNamedSystem("steady", ConstantVectorSource(steady)).get_output_port(0)
        if config.calm is None:
            builder.ExportInput(builder.AddNamedSystem("position_unused", PassThrough(3)).get_input_port(), "position")
            builder.ExportOutput(ambient, "wind")
        else:
            calm = builder.AddNamedSystem("calm", _calm_mask(config.calm))
            stack = builder.AddNamedSystem("stack_position_wind", Multiplexer([3, 3]))
            builder.ExportInput(stack.get_input_port(0), "position")
            builder.Connect(ambient, stack.get_input_port(1))
            builder.Connect(stack.get_output_port(0), calm.get_input_port(0))
            builder.ExportOutput(calm.get_output_port(0), "wind")
        builder.BuildInto(self)
        self.set_name("wind")


def _calm_mask(calm: CalmShaft) -> SymbolicVectorSystem:
    """``[position; wind] -> wind``, zero inside ``calm`` (:meth:`CalmShaft.contains`)."""
    p, w = MakeVectorVariable(3, "p"), MakeVectorVariable(3, "w")
    inside = calm.contains(p)
    return output_map(np.concatenate([p, w]), [if_then_else(inside, 0.0, wi) for wi in w])
