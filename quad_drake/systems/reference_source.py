"""The trajectory generator's output as a Drake system: ``x_ref(t)``, ``u_ref(t)`` from a plan."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import (
    BasicVector,
    Diagram,
    DiagramBuilder,
    LeafSystem,
    ValueProducer,
)
from pydrake.systems.primitives import Demultiplexer, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from quad_drake.leaf_systems import WithoutContinuousState


class ReferenceSource(WithoutContinuousState, LeafSystem):
    """Outputs ``x_ref`` (12) and ``u_ref`` (4) of a :class:`quad_drake.planning.reference.Reference`
    at the context time (Fig. 1.5's "trajectory generation" block).

    The plan starts at ``start_time_s``; after its end the reference hovers at its final position.
    States and inputs are mutually consistent (flat map, section 3.3), so the LQR feed-forward
    ``u_ref`` flies the control model along ``x_ref`` exactly. Both outputs depend on time only and
    share one flat-map evaluation per context and time: a Drake cache entry ``[x_ref, u_ref]``
    (16) whose only prerequisite is the time, so one source can serve several contexts.
    """

    def __init__(self, reference, start_time_s: float = 0.0):
        super().__init__()
        self.reference = reference
        self.start_time_s = float(start_time_s)
        self._flat = self.DeclareCacheEntry(
            "x_ref and u_ref (flat map)",
            ValueProducer(allocate=AbstractValue.Make(BasicVector(16)).Clone, calc=self._calc_flat),
            prerequisites_of_calc={self.time_ticket()},
        )
        needs = {self._flat.ticket()}
        self.DeclareVectorOutputPort("x_ref", 12, self._calc_x_ref, prerequisites_of_calc=needs)
        self.DeclareVectorOutputPort("u_ref", 4, self._calc_u_ref, prerequisites_of_calc=needs)

    def _calc_flat(self, context, value):
        x, u = self.reference.states_inputs([context.get_time() - self.start_time_s])
        value.get_mutable_value().SetFromVector(np.concatenate([x[0], u[0]]))

    def _calc_x_ref(self, context, output):
        output.SetFromVector(self._flat.Eval(context).value()[:12])

    def _calc_u_ref(self, context, output):
        output.SetFromVector(self._flat.Eval(context).value()[12:])


class SampledReferenceSource(Diagram):
    """:class:`ReferenceSource` for a controller sampling every ``period_s``, in C++: a
    ``TrajectorySource`` of the piecewise-linear interpolant through the flat map's values at the
    sample times ``k period_s`` (evaluated once, vectorised), then the final hover. At the sample
    times — the only times a sampling controller reads — it equals :class:`ReferenceSource` to
    rounding. Outputs ``x_ref`` (12) and ``u_ref`` (4)."""

    def __init__(self, reference, period_s: float):
        super().__init__()
        self.reference = reference
        count = int(np.ceil(reference.duration / period_s)) + 2  # through the first hover sample
        times = period_s * np.arange(count)
        x, u = reference.states_inputs(times)
        values = np.hstack([x, u]).T
        # Past the last sample the reference hovers: a flat segment to far beyond any flight.
        times = np.append(times, times[-1] + HOVER_HORIZON_S)
        values = np.hstack([values, values[:, -1:]])
        builder = DiagramBuilder()
        source = builder.AddNamedSystem("samples", TrajectorySource(PiecewisePolynomial.FirstOrderHold(times, values)))
        split = builder.AddNamedSystem("split", Demultiplexer([12, 4]))
        builder.Connect(source.get_output_port(0), split.get_input_port(0))
        builder.ExportOutput(split.get_output_port(0), "x_ref")
        builder.ExportOutput(split.get_output_port(1), "u_ref")
        builder.BuildInto(self)
        self.set_name("sampled_reference")


HOVER_HORIZON_S = 1e6
"""How long after its last sample a :class:`SampledReferenceSource` keeps hovering (s)."""
