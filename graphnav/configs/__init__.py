"""The packaged configs (TOML data files), found by name: ``graphnav run default``."""
