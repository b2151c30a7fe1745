"""topo_spn: topological maps of buildings with sum-product networks.

Subpackages (arrows point inward; only ``ros`` imports rclpy):
``spn`` the SPN engine, ``graph`` the map model and templates, ``models`` the template and
place-grid methods, ``classifier`` the place classifier (scan -> category likelihoods),
``mapping`` the topological mapper, ``data`` bags and datasets, ``ros`` the nodes.
"""

__version__ = "0.1.0"
