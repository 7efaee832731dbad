"""The package version (one place; sea_opt.__version__ re-exports it)."""

__version__ = "0.1.0"
