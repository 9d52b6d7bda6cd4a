"""qpctrl package (see README)."""
