"""gt_bringup: the whole gt graph (launch file, graph file) and the graph-file reader both launchers use."""
from gt_bringup.graph import Graph, GraphError, NodeSpec, load_graph, parse_bool, parse_overrides, ros_value

__all__ = ["Graph", "GraphError", "NodeSpec", "load_graph", "parse_bool", "parse_overrides", "ros_value"]
