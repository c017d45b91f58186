"""The numerical core: curve types, the arc-length profile and outline features.

Nothing here touches files.
"""
