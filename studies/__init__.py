"""tetheropt.studies: the shipped study files (TOML), found by name through :mod:`tetheropt.resources`."""
