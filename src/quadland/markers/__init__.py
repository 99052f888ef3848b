"""Landmark designs and printable marker files."""
