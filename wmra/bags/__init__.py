"""Runs and recordings as ROS 2 bags (MCAP): export, record, read and replay.

Needs the ``bags`` extra (``pip install 'wmra[bags]'``: rosbags). See ``docs/bags.md``.
The square experiment's recorder (:mod:`wmra.bags.record`) and its replay
(:mod:`wmra.bags.replay`) also need the ``odometry`` extra, so they are imported from
their modules, not from here.
"""

from .errors import BagError, BagTopicError, DepthEncodingError
from .export import LEVEL_FIELDS, STEP_FIELDS, TOPICS, export_log
from .links import LinkTree
from .writer import BagWriter, check_bag_path

__all__ = [
    "LEVEL_FIELDS",
    "STEP_FIELDS",
    "TOPICS",
    "BagError",
    "BagTopicError",
    "BagWriter",
    "DepthEncodingError",
    "LinkTree",
    "check_bag_path",
    "export_log",
]
