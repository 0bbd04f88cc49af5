"""tracking: the vision front end (frames in, plain data out)."""
