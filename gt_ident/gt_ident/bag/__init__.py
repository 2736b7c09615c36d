"""Recording, reading and replaying rosbag2 MCAP bags.

The public API of the subpackage (no ROS needed): ``format`` (the writer, QoS, metadata.yaml) and
``reader`` (the crash-tolerant reader). The ROS nodes ``recorder`` and ``player`` live here too but are
not imported by this package's ``__init__`` (they need rclpy).
"""
from gt_ident.bag.format import BagWriter, QosProfile, TopicSpec
from gt_ident.bag.reader import BagContents, BagError, read_bag

__all__ = ["BagContents", "BagError", "BagWriter", "QosProfile", "TopicSpec", "read_bag"]
