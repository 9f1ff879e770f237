"""rosbag2-compatible recording and replay (MCAP storage, metadata version 9) on rclpy and the ``mcap`` library.

``BagWriter``/``BagReader`` work on serialized messages without a running graph; ``Recorder``/``Player`` are
rclpy nodes for in-process use; ``reindex`` rebuilds a damaged or unfinished bag; ``cli.main`` is
``explore-bag record | play | info | reindex``.
"""

from semantic_exploration.ros.bag.player import Player
from semantic_exploration.ros.bag.reader import BagError, BagMessage, BagProblem, BagReader, TopicInfo
from semantic_exploration.ros.bag.recorder import Recorder
from semantic_exploration.ros.bag.reindex import ReindexError, ReindexReport, reindex
from semantic_exploration.ros.bag.writer import BagWriter

__all__ = [
    "BagError",
    "BagMessage",
    "BagProblem",
    "BagReader",
    "BagWriter",
    "Player",
    "Recorder",
    "ReindexError",
    "ReindexReport",
    "TopicInfo",
    "reindex",
]
