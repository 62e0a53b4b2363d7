"""Data files that ship with papilio: planforms, body profiles, keyframes, presets, networks."""

import pathlib

DATA_DIR = pathlib.Path(__file__).parent
"""The folder of these files; each says its source in its own header."""
