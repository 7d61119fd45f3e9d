"""dancekit's own starter material: a keyed move library, synthesised
training music and a scripted choreographer that dances one to the other.

Everything here is deterministic code; the built-in ``dancekit/genres/starter`` pack
is made from :func:`starter_takes` by the ordinary build-pack pipeline.
"""
from .moves import FAMILIES, MOVES, Move, moves_in
from .music import demo_song, make_song
from .choreographer import choreograph, plan_dance, perform, starter_takes

__all__ = ["FAMILIES", "MOVES", "Move", "moves_in", "make_song", "demo_song", "choreograph", "plan_dance", "perform",
           "starter_takes"]
