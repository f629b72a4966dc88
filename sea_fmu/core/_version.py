"""The version of sea-fmu (the core carries it, so every FMU bundle knows its own)."""

__version__ = "0.2.0"
