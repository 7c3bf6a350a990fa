"""The trajectory generator's output as a Drake system: ``x_ref(t)``, ``u_ref(t)`` from a plan."""

from __future__ import annotations

from pydrake.systems.framework import LeafSystem


class ReferenceSource(LeafSystem):
    """Outputs ``x_ref`` (12) and ``u_ref`` (4) of a :class:`quad_drake.planning.reference.Reference`
    at the context time (Fig. 1.5's "trajectory generation" block).

    The plan starts at ``start_time_s``; after its end the reference hovers at its final position.
    States and inputs are mutually consistent (flat map), so the LQR feed-forward ``u_ref`` flies
    the control model along ``x_ref`` exactly. Both outputs depend on time only.
    """

    def __init__(self, reference, start_time_s: float = 0.0):
        super().__init__()
        self.reference = reference
        self.start_time_s = float(start_time_s)
        self._cache_time = None
        self.DeclareVectorOutputPort("x_ref", 12, self._calc_x_ref, prerequisites_of_calc={self.time_ticket()})
        self.DeclareVectorOutputPort("u_ref", 4, self._calc_u_ref, prerequisites_of_calc={self.time_ticket()})

    def _evaluate(self, context):
        t = context.get_time()
        if t != self._cache_time:  # both ports at the same instant: one flat-map evaluation
            x, u = self.reference.states_inputs([t - self.start_time_s])
            self._cache = (x[0], u[0])
            self._cache_time = t
        return self._cache

    def _calc_x_ref(self, context, output):
        output.SetFromVector(self._evaluate(context)[0])

    def _calc_u_ref(self, context, output):
        output.SetFromVector(self._evaluate(context)[1])

