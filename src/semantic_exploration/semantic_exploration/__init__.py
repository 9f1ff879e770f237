"""Learning autonomous exploration and mapping with semantic vision (Zhi, He, Schwertfeger, IVSP 2019).

The shared library: simulator, perception, mapping, policy, training, evaluation, and (in ``ros``)
the only code that imports rclpy.
"""

__version__ = "0.1.0"
