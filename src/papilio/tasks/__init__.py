"""What a flight is for: the task registry and the fitnesses that score flights."""
