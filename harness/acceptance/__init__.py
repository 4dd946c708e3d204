"""The acceptance evidence pack: the requirements matrix over a set of runs, the signed-off zip and its manifest."""
