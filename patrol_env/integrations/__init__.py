"""Adapters of the patrol envs to learning libraries (optional dependencies, imported on use)."""
