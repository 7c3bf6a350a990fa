"""The state outputs every plant declares, so a controller never cares which plant it flies."""


def declare_state_outputs(system, wind_port, calc_x, calc_position) -> None:
    """Declare ``x`` (12, the state of docs/conventions.md with ground velocity) and ``position`` (3).

    ``x`` depends on the continuous state and the wind only, and ``position`` on the state only,
    so a position-dependent wind source or a controller closes no algebraic loop.
    """
    system.DeclareVectorOutputPort(
        "x", 12, calc_x,
        prerequisites_of_calc={system.xc_ticket(), system.input_port_ticket(wind_port.get_index())},
    )  # fmt: skip
    system.DeclareVectorOutputPort(
        "position", 3, calc_position, prerequisites_of_calc={system.xc_ticket()}
    )
