"""Command-line entry points of the composition layer (``[project.scripts]`` in pyproject.toml)."""
