"""Run configuration: the TOML schema, presets, the fast mode, and the config -> model factory."""
