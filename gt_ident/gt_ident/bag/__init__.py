"""Recording, reading and replaying rosbag2 MCAP bags.

The public API of the subpackage (no ROS needed): ``format`` (the writer, QoS, metadata.yaml) and
``reader`` (the crash-tolerant reader, streaming in log-time order), ``records`` (MCAP records) and ``cdr``
(schemas, CDR), ``repair`` (`gt-bag repair`); the readers of a unit's roles, ``join`` (a bag's topics joined
into rows) and ``importer`` (CSV / Parquet), which `gt_ident.data` checks. The ROS nodes ``recorder`` and ``player`` live here too but are
not imported by this package's ``__init__`` (they need rclpy).
"""
from gt_ident.bag.errors import BagError, CorruptBagError, Loss, UnknownTypeError
from gt_ident.bag.format import BagWriter, QosProfile, TopicSpec
from gt_ident.bag.importer import table_columns
from gt_ident.bag.join import OuterLog, PublishedMessage, bag_columns, bag_record, outer_columns
from gt_ident.bag.reader import BagContents, BagIndex, Limits, index_bag, read_bag, stream_messages

from gt_ident.bag.format import DEFAULT_QOS, message_definition
from gt_ident.bag.join import join_by_time
from gt_ident.bag.reader import iter_messages, scan_bag
from gt_ident.bag.repair import repair_bag

__all__ = ["OuterLog", "PublishedMessage", "bag_record", "outer_columns", "BagContents", "BagError", "BagIndex", "BagWriter", "CorruptBagError", "DEFAULT_QOS", "Limits", "Loss",
           "QosProfile", "TopicSpec", "UnknownTypeError", "bag_columns", "index_bag", "iter_messages",
           "join_by_time", "message_definition", "read_bag", "repair_bag", "scan_bag", "stream_messages",
           "table_columns"]
