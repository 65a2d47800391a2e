"""A plan written for UTM services and simulators (``dtapp export``): ASTM F3548-21
operational intents, sampled trajectories as CSV and QGroundControl missions."""
