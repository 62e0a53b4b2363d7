"""Trained networks that ship with papilio, flown by name.

``papilio fly --preset swallowtail --weights cruise`` replays the cruise
network without training it first. Each network is a folder in
``papilio/data/networks/`` laid out as the part of an optimize run folder that
``fly --weights`` reads: ``best_weights.json`` (the weights and their
``[controller]``) and ``config.toml`` (the config it was trained with), plus a
``SOURCE`` file saying how it was made.
"""

from __future__ import annotations

import pathlib

from papilio.data import DATA_DIR

NETWORK_DIR = DATA_DIR / "networks"
"""Folder of the shipped networks, one subfolder each."""


def names() -> tuple[str, ...]:
    """The shipped networks' names, sorted."""
    if not NETWORK_DIR.is_dir():
        return ()
    return tuple(sorted(path.name for path in NETWORK_DIR.iterdir()
                        if (path / "best_weights.json").is_file()))


def resolve(weights: str | pathlib.Path) -> pathlib.Path:
    """The folder that --weights names: a run folder where one exists at that
    path, else the shipped network of that name, else the path unchanged (so
    that reading it reports it missing)."""
    path = pathlib.Path(weights)
    if path.exists() or str(weights) not in names():
        return path
    return NETWORK_DIR / str(weights)
