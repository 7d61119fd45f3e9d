"""Fuzzing the readers of untrusted files (hypothesis): the BVH and Tang importers, the pack
manifest and arrays, the markers and constraints files. The property everywhere: the only
exception is a DancekitError (a one-line message for the user), never a traceback.

The default run draws a few hundred examples per reader; ``DANCEKIT_FUZZ_EXAMPLES=N`` draws
N (e.g. 20000 for the BVH parser in a long run; the ``slow`` tests use several thousand).
"""
from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dancekit.errors import DancekitError
from dancekit.plugins import host
from tests.test_errors import BVH as BVH_HEAD, ROW

EXAMPLES = int(os.environ.get("DANCEKIT_FUZZ_EXAMPLES", "200"))
FUZZ = settings(max_examples=EXAMPLES, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])

BVH = BVH_HEAD + ROW * 3  # tests/test_errors.py's file, with its three frames
TOKENS = ["{", "}", "JOINT", "ROOT", "End", "Site", "OFFSET", "CHANNELS", "MOTION", "Frames:", "Frame", "Time:",
          "Xrotation", "Yrotation", "Zrotation", "Xposition", "0", "1", "-1", "3", "6", "9", "1e308", "-1e-320",
          "nan", "inf", "0.0000000000000000000000000001", "\u00b3", "\u0663", "Hips", "\n", " ", "\t", "\r\n", ":"]


@st.composite
def mutated(draw, text: str, tokens=TOKENS):
    """``text`` with a few spans replaced by random tokens or characters."""
    for _ in range(draw(st.integers(1, 4))):
        a = draw(st.integers(0, len(text)))
        b = draw(st.integers(a, min(len(text), a + 40)))
        piece = draw(st.one_of(st.lists(st.sampled_from(tokens), max_size=6).map(" ".join),
                               st.text(max_size=12)))
        text = text[:a] + piece + text[b:]
    return text


def _only_dancekit_errors(fn, *args, **kw):
    try:
        return fn(*args, **kw)
    except DancekitError as e:
        assert str(e).strip(), f"{type(e).__name__} with no message"  # it must name the problem
        return None


@FUZZ
@given(mutated(BVH))
def test_bvh_parser_raises_only_dancekit_errors(text):
    from dancekit_plugins.bvh import parse_bvh

    _only_dancekit_errors(parse_bvh, text, "fuzz.bvh")


@settings(max_examples=max(20, EXAMPLES // 4), deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(text=mutated(BVH))
def test_bvh_import_raises_only_dancekit_errors_and_writes_nothing(tmp_path, text):
    from dancekit_plugins.bvh import BvhImporter

    f = tmp_path / "fuzz.bvh"
    f.write_bytes(text.encode("utf-8", "surrogatepass"))
    before = sorted(tmp_path.iterdir())
    _only_dancekit_errors(BvhImporter().read, f)
    assert sorted(tmp_path.iterdir()) == before


# -- Tang takes: positions with dropouts, NaN, absurd values, collapses ----------------------
def _pose():
    """A plausible 23-point Tang pose (cm, offsets from the centre) for a dancer standing."""
    from dancekit_plugins.tang import ARMS, HEAD, LEGS, PELVIS

    p = np.zeros((23, 3))
    p[PELVIS] = [0, 100, 0]
    for side, (hip, knee, ankle, f1, f2) in zip((1, -1), LEGS):
        p[hip], p[knee], p[ankle] = [9 * side, 95, 0], [10 * side, 50, 2], [10 * side, 8, 0]
        p[f1], p[f2] = [10 * side, 2, 15], [10 * side, 2, -5]
    for side, (sh, el, wr, hand) in zip((1, -1), ARMS):
        p[sh], p[el], p[wr], p[hand] = [18 * side, 145, 0], [40 * side, 140, 0], [62 * side, 138, 0], [70 * side, 137, 0]
    p[HEAD[0]], p[HEAD[1]] = [6, 165, 5], [-6, 165, 5]
    p[21], p[22] = [64, 136, 4], [-64, 136, 4]
    return p


VALUES = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([0.0, 1e300, -1e300, 1e-320]))


@st.composite
def tang_take(draw):
    F = draw(st.integers(2, 30))
    t = np.arange(F)[:, None, None] / 25.0
    sk = np.broadcast_to(_pose(), (F, 23, 3)) + 5.0 * np.sin(3.0 * t + np.arange(23)[None, :, None])
    sk = np.array(sk)
    center = np.zeros((F, 3))
    for _ in range(draw(st.integers(0, 6))):
        kind = draw(st.sampled_from(["point", "frame", "joint_run", "center"]))
        f = draw(st.integers(0, F - 1))
        v = draw(VALUES)
        if kind == "point":
            sk[f, draw(st.integers(0, 22)), draw(st.integers(0, 2))] = v
        elif kind == "frame":
            sk[f] = v
        elif kind == "joint_run":
            sk[f:f + draw(st.integers(1, 10)), draw(st.integers(0, 22))] = v
        else:
            center[f] = v
    return sk, center


@FUZZ
@given(take=tang_take())
def test_tang_import_raises_only_dancekit_errors(tmp_path, take):
    from dancekit_plugins.tang import TangImporter

    sk, center = take
    d = tmp_path / "DANCE_W_0"
    shutil.rmtree(d, ignore_errors=True)
    d.mkdir()
    text = json.dumps({"skeletons": sk.tolist(), "center": center.tolist()})  # NaN / Infinity as JSON allows
    (d / "skeletons.json").write_text(text)
    (d / "config.json").write_text('{"start_position": 0}')
    takes = _only_dancekit_errors(TangImporter().read, d, with_audio=False)
    if takes:
        m = takes[0].motion
        assert np.isfinite(m.rotations).all() and np.isfinite(m.root_translation).all()


# -- the pack manifest and arrays ---------------------------------------------------------
def _starter_copy(tmp: Path) -> Path:
    from dancekit.resources import bundled_packs_dir

    d = tmp / "pack"
    shutil.rmtree(d, ignore_errors=True)  # a fresh copy per example: the last one edited it
    shutil.copytree(bundled_packs_dir() / "starter", d)
    return d


def _json_values():
    return st.recursive(st.one_of(st.none(), st.booleans(), st.integers(-10**20, 10**20),
                                  st.floats(allow_nan=False, allow_infinity=False), st.text(max_size=8)),
                        lambda c: st.one_of(st.lists(c, max_size=3), st.dictionaries(st.text(max_size=6), c, max_size=3)),
                        max_leaves=6)


@st.composite
def manifest_edit(draw, manifest: dict):
    """A copy of ``manifest`` with a few values replaced, keys dropped or lists cut."""
    m = json.loads(json.dumps(manifest))
    for _ in range(draw(st.integers(1, 3))):
        path, node = [], m
        while isinstance(node, (dict, list)) and node and draw(st.booleans()):
            key = draw(st.sampled_from(sorted(node) if isinstance(node, dict) else list(range(len(node)))))
            path.append(key)
            parent, node = node, node[key]
        if not path:
            continue
        op = draw(st.sampled_from(["replace", "drop", "cut"]))
        if op == "drop" and isinstance(parent, dict):
            del parent[path[-1]]
        elif op == "cut" and isinstance(node, list):
            parent[path[-1]] = node[:draw(st.integers(0, len(node)))]
        else:
            parent[path[-1]] = draw(_json_values())
    return m


_MANIFEST = json.loads((Path(__file__).resolve().parent.parent / "dancekit" / "genres" / "starter"
                        / "pack.json").read_text())


@settings(max_examples=max(20, EXAMPLES // 2), deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(m=manifest_edit(_MANIFEST), resign=st.booleans())
def test_pack_manifest_raises_only_dancekit_errors(tmp_path, m, resign):
    """Edited pack.json, as found or re-signed with the tool's digest (so the checks behind
    the digest are reached): loading gives a DancekitError or a pack, never a traceback."""
    from dancekit.pack import load_pack, sign_manifest

    d = _starter_copy(tmp_path)
    if resign:
        try:
            m = sign_manifest(m)
        except (ValueError, TypeError):
            return  # not JSON-able: dancekit's writer would never have produced it
    (d / "pack.json").write_text(json.dumps(m))
    pack = _only_dancekit_errors(load_pack, d, host())
    if pack is not None:
        assert pack.n_segments > 0


@settings(max_examples=max(20, EXAMPLES // 4), deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_pack_arrays_raise_only_dancekit_errors(tmp_path, data):
    """Re-signed packs whose arrays were changed in dtype, shape or values."""
    from dancekit.pack import load_pack
    from dancekit.pack_arrays import write_npz
    from tests.test_pack import resign

    d = _starter_copy(tmp_path)
    part = data.draw(st.sampled_from(["library.npz", "graph.npz", "features.npz", "model.npz"]))
    with np.load(d / part) as z:
        arrays = {k: z[k] for k in z.files}
    key = data.draw(st.sampled_from(sorted(arrays)))
    a = arrays[key]
    op = data.draw(st.sampled_from(["float", "int", "flat", "cut", "values", "drop"]))
    if op == "float":
        arrays[key] = a.astype(np.float64)
    elif op == "int":
        arrays[key] = np.nan_to_num(a.astype(np.float64), nan=0, posinf=0, neginf=0).astype(np.int64)
    elif op == "flat":
        arrays[key] = a.ravel()
    elif op == "cut":
        arrays[key] = a[: data.draw(st.integers(0, max(len(a) - 1, 0)))] if a.ndim else a
    elif op == "values" and a.size:
        b = a.astype(np.float64).copy()
        b.flat[data.draw(st.integers(0, a.size - 1))] = data.draw(VALUES)
        arrays[key] = b.astype(a.dtype) if a.dtype.kind == "f" else b
    else:
        del arrays[key]
    write_npz(d / part, arrays)
    resign(d)
    _only_dancekit_errors(load_pack, d, host())


# -- markers and constraints files --------------------------------------------------------
@FUZZ
@given(doc=_json_values())
def test_constraints_file_raises_only_dancekit_errors(tmp_path, doc):
    from dancekit.synth import load_constraints

    f = tmp_path / "c.json"
    f.write_text(json.dumps({"pins": doc}) if isinstance(doc, list) else json.dumps(doc))
    pins = _only_dancekit_errors(load_constraints, f)
    if pins is not None:
        assert all(isinstance(t, float) and isinstance(s, int) for t, s in pins)


@FUZZ
@given(m=manifest_edit({"version": 1, "fps": 30.0, "bpm": 120.0, "beat_times": [0.0, 0.5, 1.0, 1.5],
                        "beat_frames": [0, 15, 30, 45], "downbeat_indices": [0],
                        "time_signature": {"beats_per_bar": 4, "beat_unit": 4}}))
def test_markers_validation_raises_only_dancekit_errors(m):
    from dancekit.markers import validate_markers

    _only_dancekit_errors(validate_markers, m)


_MARKERS = {"version": 1, "fps": 30.0, "bpm": 120.0, "beat_times": [0.0, 0.5, 1.0, 1.5],
            "beat_frames": [0, 15, 30, 45], "downbeat_indices": [0], "beat_strength": [1, 0, 0, 0],
            "segments": [{"start": 0.0, "end": 0.5, "take": "a", "take_start": 2.0}],
            "time_signature": {"beats_per_bar": 4, "beat_unit": 4}}


def test_fast_marker_check_passes_valid_markers_and_no_tuples():
    from dancekit.markers import SCHEMA_NAME
    from dancekit.resources import compiled_schema, schema_accepts

    assert compiled_schema(SCHEMA_NAME) is not None  # a declared dependency
    assert schema_accepts(SCHEMA_NAME, _MARKERS)
    # what jsonschema says is no array, jsonschema-rs would read as one: not plain JSON, not accepted
    assert not schema_accepts(SCHEMA_NAME, dict(_MARKERS, beat_times=tuple(_MARKERS["beat_times"])))


@FUZZ
@given(m=manifest_edit(_MARKERS))
def test_fast_marker_check_accepts_only_what_the_schema_accepts(m):
    """The compiled check (jsonschema-rs) only lets a markers object skip jsonschema: it
    must never pass one that jsonschema finds a problem in."""
    from dancekit.markers import SCHEMA_NAME
    from dancekit.resources import schema_accepts, schema_validator

    if schema_accepts(SCHEMA_NAME, m):
        assert not list(schema_validator(SCHEMA_NAME).iter_errors(m))


@FUZZ
@given(m=manifest_edit(_MANIFEST))
def test_fast_manifest_check_accepts_only_what_the_schema_accepts(m):
    """As for the markers: a pack manifest the compiled check passes skips jsonschema, so it
    must be one jsonschema finds nothing wrong in."""
    from dancekit.resources import schema_validator
    from dancekit.resources import schema_accepts

    assert schema_accepts("pack.schema.json", _MANIFEST)
    if schema_accepts("pack.schema.json", m):
        assert not list(schema_validator("pack.schema.json").iter_errors(m))


# -- a long run --------------------------------------------------------------------------
@pytest.mark.slow
@settings(max_examples=max(3000, EXAMPLES), deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(mutated(BVH))
def test_bvh_parser_long_run(text):
    from dancekit_plugins.bvh import parse_bvh

    _only_dancekit_errors(parse_bvh, text, "fuzz.bvh")


# -- the command line -----------------------------------------------------------------------
CLI_TOKENS = ["--pack", "starter", "nosuch", "--out", "o", "--format", "glb", "bvh", "csv", "npz", "--fps", "0", "1e9",
              "-1", "nan", "--lambda", "1e308", "--jobs", "0", "999", "--start", "--end", "10", "--name", "../x",
              "--pin", "3=2", "x=y", "--json", "--genre", "waltz", "--unit", "bar", "beat", "--walks", "--folds",
              "--test", "--three", "cdn", "--html", "--blend", "--solver", "cpu", "numpy", "--scheduler",
              "--force", "--no-foot-lock", "--division-gap", "--graph", "sparse", "info", "missing.wav", "song.ogg",
              "take.bvh", ".", "--version", "--help", "--units", "cm", "--importer", "tang", "--min-motion", "--rating",
              "paper", "--learner", "boosted", "\x00", "\u00e9", "", "trunc.npz", "bad.bvh", "notes.txt",
              "empty.wav"]
CLI_COMMANDS = ["synth", "export", "inspect", "pack", "packs", "plugins", "validate", "preview", "build-pack", "eval"]


@settings(max_examples=max(30, EXAMPLES // 2), deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(cmd=st.sampled_from(CLI_COMMANDS),
       argv=st.lists(st.one_of(st.sampled_from(CLI_TOKENS), st.text(max_size=8)), max_size=7))
def test_cli_arguments_give_exit_codes_not_tracebacks(tmp_path, monkeypatch, capsys, cmd, argv):
    """Random argument lists for every command (nothing there to dance: no music, no takes): the
    exit status is one the interface documents, no traceback is printed, nothing is written."""
    from dancekit.cli import main

    monkeypatch.chdir(tmp_path)
    if cmd == "eval" and "--starter" in argv:  # a real evaluation, not a parsing question
        return
    # broken files to point the arguments at: a cut .npz, a BVH without motion, text, an empty wav
    (tmp_path / "trunc.npz").write_bytes(b"PK\x03\x04" + b"\x00" * 60)
    (tmp_path / "bad.bvh").write_text("HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n")
    (tmp_path / "notes.txt").write_text("not music")
    (tmp_path / "empty.wav").write_bytes(b"")
    before = sorted(p.name for p in tmp_path.iterdir())
    code = main([cmd] + argv)
    captured = capsys.readouterr()
    assert code in (0, 1, 2), (cmd, argv, code, captured.err[-500:])
    assert "Traceback" not in captured.err and "Traceback" not in captured.out, (cmd, argv, captured.err[-800:])
    if code != 0:
        assert sorted(p.name for p in tmp_path.iterdir()) == before, (cmd, argv)
