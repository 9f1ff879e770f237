"""Non-learned exploration baselines: classical frontier exploration."""
