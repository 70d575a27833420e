"""Small probes of the libraries binswarm builds on: the measurements behind its settings."""
