"""tetheropt.problems: the shipped problem files (TOML), found by name through :mod:`tetheropt.resources`."""
