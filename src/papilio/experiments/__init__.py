"""Experiments that leave run folders: fly, optimise (on local threads or Ray) and sweep."""
