"""Studies of jaxbiped's own optima that `jaxbiped reproduce` does not run (no baseline)."""
