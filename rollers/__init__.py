"""Command line of the roller toolkit: thin wrappers that compose the four packages."""
