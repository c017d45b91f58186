"""Localization: readings from series, segment searches, least squares, candidates."""
