"""Learning autonomous exploration and mapping with semantic vision (Zhi, He, Schwertfeger, IVSP 2019).

The shared library: simulator, perception, mapping, policy, training, evaluation, and (in ``ros``)
the only code that imports rclpy. Importing it registers the Gymnasium env ``SemanticExploration-v0``
(:mod:`semantic_exploration.gym`; the env's modules load only when one is made).
"""

from semantic_exploration.gym import register_envs as _register_envs

__version__ = "0.1.0"

_register_envs()
