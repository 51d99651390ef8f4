"""Value functions: SOM value map, Q-SOM, look-up table, consolidation; their registry (``registry``)."""
