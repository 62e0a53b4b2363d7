"""Controllers that set the feathering, the networks that ship with papilio, and their optimisers."""
