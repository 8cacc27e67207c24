"""lmas-kg: an ontology-driven knowledge-graph control service for Line-Less Mobile Assembly
Systems."""

__version__ = "0.1.0"
