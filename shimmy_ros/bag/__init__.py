"""rosbag2 bags with MCAP storage from raw CDR bytes: writer, reader, crash recovery (no ROS imports).

Write a bag with :class:`BagWriter`, read a finished one with :func:`read_bag`, rebuild one whose
writer died with :func:`recover_bag`. Errors are :class:`~shimmy_ros.errors.BagError`.
"""

from shimmy_ros.bag.layout import DEFAULT_CHUNK_SIZE, mcap_file_name
from shimmy_ros.bag.metadata import RUN_CONFIG_RECORD, TopicRecord
from shimmy_ros.bag.reader import Bag, BagMessage, header_stamp_ns, read_bag
from shimmy_ros.bag.recover import RecoveryReport, recover_bag
from shimmy_ros.bag.writer import BagWriter
from shimmy_ros.errors import BagError, BagWriteError

__all__ = [
    "DEFAULT_CHUNK_SIZE",
    "RUN_CONFIG_RECORD",
    "Bag",
    "BagError",
    "BagMessage",
    "BagWriteError",
    "BagWriter",
    "RecoveryReport",
    "TopicRecord",
    "header_stamp_ns",
    "mcap_file_name",
    "read_bag",
    "recover_bag",
]
