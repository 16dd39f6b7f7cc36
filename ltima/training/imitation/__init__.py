"""Learning from the expert's labels: demonstrations (``demos``), behaviour cloning (``bc``),
DAgger (``dagger``) and the Minari export (``minari_export``)."""
