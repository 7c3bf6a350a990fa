"""What every Python LeafSystem of the library without continuous state declares."""

from __future__ import annotations


class WithoutContinuousState:
    """Mixin for a Python ``LeafSystem`` with no continuous state: a ``DoCalcTimeDerivatives``
    that does nothing.

    A Diagram asks every subsystem for its derivatives at every integrator stage. For a Python
    LeafSystem, pydrake's trampoline then looks for a Python override of ``DoCalcTimeDerivatives``;
    when the class has none, the lookup raises and catches a C++ exception before falling back to
    Drake's default: measured 3.05 µs per system per evaluation, against 0.41 µs with this empty
    override (docs/decisions.md, Compiled forms). Put it first among the bases."""

    def DoCalcTimeDerivatives(self, context, derivatives):
        pass
