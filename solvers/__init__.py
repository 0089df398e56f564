"""tetheropt.solvers: the shipped solver and MPC settings files (TOML), found by name through :mod:`tetheropt.resources`."""
