"""Ground truth of the search area: maps (``world.maps``), the world model that senses and
arbitrates (``world.model``) and the scenario a run starts from (``world.scenario``).
Conventions: docs/conventions.md."""
