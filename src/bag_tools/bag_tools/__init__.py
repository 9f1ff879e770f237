"""rosbag2-compatible recording and replay (MCAP storage, metadata version 9) on rclpy and the ``mcap`` library.

``BagWriter``/``BagReader`` work on serialized messages without a running graph; ``Recorder``/``Player`` are
rclpy nodes for in-process use; ``reindex`` rebuilds a damaged or unfinished bag; ``cli.main`` is
``explore-bag record | play | info | reindex``.
"""

from bag_tools.player import Player
from bag_tools.reader import BagError, BagMessage, BagProblem, BagReader, TopicInfo
from bag_tools.recorder import Recorder
from bag_tools.reindex import ReindexError, ReindexReport, reindex
from bag_tools.writer import BagWriter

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
