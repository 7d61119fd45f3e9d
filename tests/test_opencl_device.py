"""Choosing an OpenCL device by building on it (dancekit.opencl), with a stand-in pyopencl."""
from __future__ import annotations

import types

import pytest

from dancekit.errors import DancekitError
from dancekit.opencl import build_on_usable_device

UNKNOWN_CPU = ("clBuildProgram failed: BUILD_PROGRAM_FAILURE Build on <pyopencl.Device 'pthread-Zen5'>: "
               "error: unknown target CPU 'generic' Device pthread-Zen5 failed to build the program (options: -I x)")


def fake_cl(devices: list[tuple[str, dict[str, str | None]]], chosen: str | None = None):
    """A pyopencl stand-in: ``devices`` lists (platform, {device: build error or None});
    ``create_some_context`` returns a context on ``chosen``."""
    built = []

    class Context:
        def __init__(self, devs):
            self.devices = devs

    class Program:
        def __init__(self, ctx, source):
            self.ctx, self.source = ctx, source

        def build(self, options=()):
            err = self.ctx.devices[0].error
            if err:
                raise RuntimeError(err)
            built.append((self.ctx.devices[0].name, list(options)))
            return self

    def device(name, err, platform):
        return types.SimpleNamespace(name=name, error=err, platform=platform)

    platforms = []
    for pname, devs in devices:
        ds = [device(n, e, pname) for n, e in devs.items()]
        platforms.append(types.SimpleNamespace(name=pname, get_devices=lambda ds=ds: ds))
    by_name = {d.name: d for p in platforms for d in p.get_devices()}
    cl = types.SimpleNamespace(get_platforms=lambda: platforms, Context=Context, Program=Program,
                               create_some_context=lambda interactive=False: Context([by_name[chosen]]))
    return cl, built


def test_the_first_device_that_builds_is_used(monkeypatch):
    monkeypatch.delenv("PYOPENCL_CTX", raising=False)
    cl, built = fake_cl([("pip PoCL", {"pthread-Zen5": UNKNOWN_CPU}),
                         ("Debian PoCL", {"pthread-skylake-avx512": None, "other": None})])
    ctx, prg = build_on_usable_device(cl, "kernel", ["-DNWIN=3"])
    assert [d.name for d in ctx.devices] == ["pthread-skylake-avx512"]
    assert built == [("pthread-skylake-avx512", ["-DNWIN=3"])]
    assert prg.ctx is ctx


def test_no_device_that_builds_names_each_device_and_the_fix(monkeypatch):
    monkeypatch.delenv("PYOPENCL_CTX", raising=False)
    cl, _ = fake_cl([("pip PoCL", {"pthread-Zen5": UNKNOWN_CPU}), ("pip PoCL", {"pthread-Zen5": UNKNOWN_CPU}),
                     ("GPU", {"gpu0": "error: out of resources"})])
    with pytest.raises(DancekitError) as e:
        build_on_usable_device(cl, "kernel", what="the opencl solver")
    msg = str(e.value)
    assert msg.startswith("the opencl solver: no OpenCL device here can build")
    assert "pthread-Zen5 (pip PoCL): error: unknown target CPU 'generic'" in msg
    assert "gpu0 (GPU): error: out of resources" in msg
    assert msg.count("pthread-Zen5") == 1  # listed twice by the loader, cut before PoCL repeats it
    assert "apt install pocl-opencl-icd" in msg and "--solver cpu" in msg


def test_other_build_failures_give_the_generic_fix(monkeypatch):
    monkeypatch.delenv("PYOPENCL_CTX", raising=False)
    cl, _ = fake_cl([("GPU", {"gpu0": "error: out of resources"})])
    with pytest.raises(DancekitError, match=r"pip install 'dancekit\[opencl\]'.*PYOPENCL_CTX") as e:
        build_on_usable_device(cl, "kernel")
    assert "pocl-opencl-icd" not in str(e.value)


def test_no_platform_at_all(monkeypatch):
    monkeypatch.delenv("PYOPENCL_CTX", raising=False)
    cl, _ = fake_cl([])
    with pytest.raises(DancekitError, match=r"no OpenCL device found; pip install 'dancekit\[opencl\]'"):
        build_on_usable_device(cl, "kernel")


def test_pyopencl_ctx_is_obeyed_and_not_second_guessed(monkeypatch):
    devices = [("pip PoCL", {"pthread-Zen5": UNKNOWN_CPU}), ("Debian PoCL", {"pthread-skylake-avx512": None})]
    monkeypatch.setenv("PYOPENCL_CTX", "0")
    cl, built = fake_cl(devices, chosen="pthread-Zen5")
    with pytest.raises(DancekitError, match="PYOPENCL_CTX selects cannot build.*unknown target CPU"):
        build_on_usable_device(cl, "kernel")
    assert built == []  # no silent fallback to a device the user did not pick
    cl, built = fake_cl(devices, chosen="pthread-skylake-avx512")
    ctx, _ = build_on_usable_device(cl, "kernel")
    assert [d.name for d in ctx.devices] == ["pthread-skylake-avx512"]
