"""quadland: vision-based autonomous landing for small quadrotors."""

__version__ = "0.1.0"
