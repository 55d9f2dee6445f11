"""berryrl: viewpoint-optimisation environment and agents (see the berryrl issue)."""
