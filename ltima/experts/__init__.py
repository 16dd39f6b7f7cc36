"""The MILP expert: the paper's formulation (``milp``, one function per constraint family, named
by equation; ``obstacles``, ``rows``), terminal costs (``terminal``, ``cost_to_go``), strategies
(``strategies``: receding horizon, fixed horizon, shortest time), solver backends (``solvers``),
the expert as a policy (``policy``) and the paper's scenarios flown (``paper``)."""
