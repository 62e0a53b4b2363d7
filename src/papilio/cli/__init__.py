"""The `papilio` command: parses arguments and calls the library (papilio.cli.app)."""

from papilio.cli.app import main

__all__ = ["main"]
