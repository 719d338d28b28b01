"""The arena: map, simulation core, perception and the PettingZoo env."""
