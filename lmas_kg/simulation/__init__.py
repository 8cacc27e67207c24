"""The discrete-event simulation that drives the physical side of an execution."""
