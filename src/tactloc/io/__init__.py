"""The I/O layer: YAML shapes, MCAP logs and JSON/MCAP results to and from core types."""
