"""Policies as objects: the network (``net``) and its compiled forward pass (``inference``), the
learned policy and its checkpoint (``learned``), the SB3 adapter (``sb3``), baselines
(``baselines``), the safety shield (``shield``), and the registry that resolves a policy spec
(``registry.make_policy``), above everything it builds."""
