"""The compiled path: whole flights stepped by the papilio.drive plugin in C."""
