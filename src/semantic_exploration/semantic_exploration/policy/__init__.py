"""The actor-critic that picks one of the six actions from the egocentric map crops."""

from semantic_exploration.policy.actor_critic import ActorCritic, LiteConvTrunk, build_policy

__all__ = ["ActorCritic", "LiteConvTrunk", "build_policy"]
