"""The version of sldv: one place, read by the package metadata (setup.cfg) and by the files sldv writes."""

__all__ = ["__version__"]

__version__ = "0.1.0"
