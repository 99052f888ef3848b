"""Vehicle backends: one module per vehicle, all speaking quadland.messages."""
