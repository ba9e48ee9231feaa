"""Deployment: the `studio` command, the launcher, Zenoh and studio configs, unit templates."""
