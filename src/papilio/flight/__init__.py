"""Flights on the Python path: their parameters, records and samples, courses, trajectories and summaries."""
