"""Environments and the factories that batch them (see gazebench.envs.factory)."""
