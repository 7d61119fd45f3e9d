"""Built-in choreography methods for ``dancekit eval``: dancekit, sms, rhythm, random, oracle.

The implementations live in :mod:`dancekit.methods`; this plugin registers them
through the ``dancekit_methods`` hook like any third-party method would.
"""
from dancekit.hookspecs import hookimpl
from dancekit.methods import builtin_methods


@hookimpl
def dancekit_methods():
    return builtin_methods()
