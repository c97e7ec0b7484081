"""pioneer-bridge: drive a Pioneer robot from Python with a dual fuzzy controller."""

__version__ = "0.1.0"
