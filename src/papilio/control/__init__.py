"""Controllers that set the feathering, the networks that ship with papilio, and the optimisers that find their weights."""
