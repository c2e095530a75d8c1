"""The package version (``pyproject.toml``'s ``version``), low enough for every layer to read."""

__version__ = "0.1.0"
