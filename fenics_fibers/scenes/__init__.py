"""Scenes: declarative TOML scenes, the tensile test, local probes, bead probes and the parameter study."""
