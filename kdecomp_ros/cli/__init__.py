"""The `kdecomp` command: thin verbs around the core's experiment functions."""
