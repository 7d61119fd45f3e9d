"""Choosing an OpenCL device that can build dancekit's kernels.

A machine can list an OpenCL device that cannot compile anything: the PoCL that
``pip install 'dancekit[opencl]'`` brings (pocl-binary-distribution 3.0, LLVM 14)
lists newer CPUs (AMD Zen 5, say) but fails every build with "unknown target CPU
'generic'". So the choice is by building, not by listing:

- ``PYOPENCL_CTX`` set: that device (pyopencl's own rule); a failed build is an error.
- otherwise: every device of every platform in the order the loader lists them, and
  the first one that builds the program is used.

Both the OpenCL solver (:mod:`dancekit_plugins.solver_opencl`) and the OpenCL
correlation stage (:mod:`dancekit.correlations`) choose their device here.
"""
from __future__ import annotations

import os

from .errors import DancekitError

INSTALL_HINT = "pip install 'dancekit[opencl]'"
#: what a build error containing this means, and the fix
_UNKNOWN_CPU = ("unknown target CPU", "this OpenCL runtime's compiler does not know this CPU (the pip PoCL, "
                "LLVM 14, predates it): install a newer PoCL (Debian/Ubuntu: apt install pocl-opencl-icd)")


def import_pyopencl(what: str):
    """pyopencl, or a :class:`DancekitError` saying that ``what`` needs it and how to install it."""
    try:
        import pyopencl
    except Exception:
        raise DancekitError(f"{what} needs pyopencl and an OpenCL device: {INSTALL_HINT}") from None
    return pyopencl


def _first_line(exc: Exception) -> str:
    """The compiler's own complaint (from its first "error:") or the exception, on one line."""
    text = " ".join(str(exc).split())
    i = text.find("error:")
    if i < 0:
        return f"{type(exc).__name__}: {text[:160]}"
    text = text[i:]
    for end in (" Device ", " (options"):  # PoCL repeats the device and the options after it
        text = text.split(end)[0]
    return text[:160]


def build_on_usable_device(cl, source: str, options=(), what: str = "the OpenCL path"):
    """``(context, program)``: ``source`` built on the first device that can build it.

    Parameters
    ----------
    cl : the pyopencl module (passed in, so that a caller can hand it a stand-in)
    source : OpenCL C program text
    options : build options (``-D`` defines)
    what : names the caller in errors ("the opencl solver")

    Raises
    ------
    DancekitError
        No device, or none that builds ``source``: the message names each device tried,
        its compiler's complaint and the fix.
    """
    options = list(options)
    if os.environ.get("PYOPENCL_CTX"):
        try:
            ctx = cl.create_some_context(interactive=False)
        except Exception as e:
            raise DancekitError(f"{what}: PYOPENCL_CTX={os.environ['PYOPENCL_CTX']!r} selects no usable "
                                f"OpenCL device ({type(e).__name__}: {e}); unset it or pick another") from None
        try:
            return ctx, cl.Program(ctx, source).build(options=options)
        except Exception as e:
            raise DancekitError(f"{what}: the OpenCL device PYOPENCL_CTX selects cannot build dancekit's "
                                f"kernels ({_first_line(e)}). Fix: " + _fix([e])) from None
    tried, errors = [], []
    try:
        platforms = cl.get_platforms()
    except Exception:
        platforms = []
    for platform in platforms:
        try:
            devices = platform.get_devices()
        except Exception:
            continue
        for dev in devices:
            try:
                ctx = cl.Context([dev])
                return ctx, cl.Program(ctx, source).build(options=options)
            except Exception as e:
                entry = f"{dev.name} ({platform.name}): {_first_line(e)}"
                if entry not in tried:  # a loader can list one runtime twice
                    tried.append(entry)
                errors.append(e)
    if not tried:
        raise DancekitError(f"{what}: no OpenCL device found; {INSTALL_HINT} (adds a CPU device), "
                            f"or use --solver cpu")
    raise DancekitError(f"{what}: no OpenCL device here can build dancekit's kernels; tried "
                        + "; ".join(tried) + ". Fix: " + _fix(errors))


def _fix(errors) -> str:
    if any(_UNKNOWN_CPU[0] in str(e) for e in errors):
        return _UNKNOWN_CPU[1] + ", or use --solver cpu"
    return f"{INSTALL_HINT} (adds a CPU device), set PYOPENCL_CTX to another device, or use --solver cpu"
