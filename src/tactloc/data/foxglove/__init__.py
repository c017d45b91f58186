"""Official Foxglove JSON schemas (see NOTICE.md)."""
