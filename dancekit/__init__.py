"""dancekit: choreograph music with beat-length pieces of captured dance.

Implements Fan, Xu and Geng, "Example-Based Automatic Music-Driven
Conventional Dance Motion Synthesis", IEEE TVCG 2012.
"""
__version__ = "0.1.0"

from .errors import DancekitError  # noqa: F401
from .hookspecs import hookimpl  # noqa: F401
