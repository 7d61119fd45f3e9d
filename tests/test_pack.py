"""Genre packs: build, round trip, schema, discovery, tamper and pickle refusal."""
import json
import os
import pickle
import shutil
from pathlib import Path

import jsonschema
import numpy as np
import pytest

from dancekit.cli import main
from dancekit.errors import PackError, PackIntegrityError
from dancekit.pack import find_pack, list_packs, load_pack
from dancekit.resources import load_schema
from dancekit.plugins import host
from tests.datapaths import data_dir


def copy_pack(src, tmp_path):
    dst = tmp_path / src.name
    shutil.copytree(src, dst)
    return dst


def resign(d, **changes):
    """Re-sign a pack after editing it, as dancekit's own writer would (file hashes and the
    digest): what a tamperer with the tool can do, so the checks behind the digest must hold."""
    import hashlib

    from dancekit.pack import sign_manifest

    m = json.loads((d / "pack.json").read_text())
    m.update(changes)
    for name in list(m["files"]):
        blob = (d / name).read_bytes()
        m["files"][name] = {"sha256": hashlib.sha256(blob).hexdigest(), "bytes": len(blob)}
    (d / "pack.json").write_text(json.dumps(sign_manifest(m)))
    return m


def test_summary_and_manifest(small_pack):
    out, summary = small_pack
    assert summary["music_takes"] == 2 and summary["pairs"] > 50
    for s in summary["sync"].values():
        # the beat clock lands inside its search (not on the edge) and on the capture's known drift
        assert not s["at_limit"] and 1.0 <= s["scale"] <= 1.025, s
        assert s["method"] == "beats" and s["confidence"] >= 2.0
        assert s["bas"] > s["bas_raw"]  # these two takes' motion beats meet the music better than raw
    m = json.loads((out / "pack.json").read_text())
    jsonschema.validate(m, load_schema("pack.schema.json"))
    assert m["genre"] == "waltz" and m["learner"]["name"] == "ridge"
    assert set(m["files"]) >= {"library.npz", "features.npz", "graph.npz", "model.npz", "model.json"}
    assert m["rating"]["kind"] == "descriptors" and summary["selected_coefficients"] == 0
    # the rating beats the constant predictor under take-grouped cross-validation (eq. 2)
    assert m["accuracy"]["ridge"] > m["accuracy"]["constant"], m["accuracy"]


def test_loads_agree_and_graph_keeps_successors(small_pack):
    out, _ = small_pack
    pack = load_pack(out, host())
    W = pack.n_segments
    assert pack.graph.costs.shape == (W, W)
    X = np.random.default_rng(0).uniform(-1, 1, size=(50, pack.model.n_features_in_))
    again = load_pack(out, host())
    np.testing.assert_array_equal(pack.model.predict(X), again.model.predict(X))
    # The graph keeps natural successors: playing a take on costs nothing.
    src, dst = pack.graph.edge_sources, pack.graph.edge_targets
    nodes = pack.graph.nodes
    successor = (pack.library.segment_take[nodes[src]] == pack.library.segment_take[nodes[dst]]) & (
        nodes[dst] == nodes[src] + 1)
    assert successor.sum() > 0.5 * W  # most segments keep their natural successor...
    assert np.all(pack.graph.costs[src[successor], dst[successor]] < 1e-6)  # ...at zero cost


def test_same_inputs_same_pack(small_pack, tmp_path, monkeypatch):
    from dancekit.build import build_pack

    out, _ = small_pack
    root = data_dir("tang2018")
    again = tmp_path / "waltz-mini"
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1700000000")
    build_pack([root / "DANCE_W_10", root / "DANCE_W_23"], "waltz", again, learner="ridge", seed=3,
               use_cache=False, beat_weight=0.05)  # the fixture's build filled the cache: this one analyses afresh
    a = json.loads((out / "pack.json").read_text())
    b = json.loads((again / "pack.json").read_text())
    for k in ("library.npz", "features.npz", "graph.npz", "model.npz", "model.json"):
        assert a["files"][k]["sha256"] == b["files"][k]["sha256"], k
    assert b["created"] == "2023-11-14T22:13:20+00:00"  # reproducible builds' SOURCE_DATE_EPOCH
    a.pop("created"), b.pop("created")
    a.pop("digest"), b.pop("digest")  # it covers "created"
    assert a == b  # nothing else in the manifest depends on when or where it was built


def test_bad_source_date_epoch_fails_before_any_work(tmp_path, monkeypatch, capsys):
    from dancekit.cli import main

    monkeypatch.setenv("SOURCE_DATE_EPOCH", "yesterday")
    out = tmp_path / "p"
    code = main(["build-pack", str(tmp_path), "--genre", "waltz", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and "SOURCE_DATE_EPOCH" in err and len(err.strip().splitlines()) == 1, err
    assert not out.exists()


def test_one_changed_byte_fails_with_checksum_message(small_pack, tmp_path):
    d = copy_pack(small_pack[0], tmp_path)
    f = d / "graph.npz"
    data = bytearray(f.read_bytes())
    data[len(data) // 2] ^= 0x01
    f.write_bytes(bytes(data))
    with pytest.raises(PackIntegrityError, match="sha256"):
        load_pack(d, host())


def test_truncated_and_missing_files_fail(small_pack, tmp_path):
    d = copy_pack(small_pack[0], tmp_path)
    f = d / "library.npz"
    f.write_bytes(f.read_bytes()[:100])
    with pytest.raises(PackIntegrityError, match="truncated"):
        load_pack(d, host())
    (d / "library.npz").unlink()
    with pytest.raises(PackIntegrityError, match="missing"):
        load_pack(d, host())


def test_manifest_that_breaks_the_schema_fails(small_pack, tmp_path):
    d = copy_pack(small_pack[0], tmp_path)
    m = json.loads((d / "pack.json").read_text())
    del m["learner"]
    (d / "pack.json").write_text(json.dumps(m))
    with pytest.raises(PackError, match="invalid"):
        load_pack(d, host())


@pytest.mark.parametrize("neighbours", [0, -3, 2.5, "eight"])
def test_a_resigned_manifest_with_an_absurd_number_of_music_neighbours_is_refused(small_pack, tmp_path, neighbours):
    d = copy_pack(small_pack[0], tmp_path)
    m = json.loads((d / "pack.json").read_text())
    assert m["rating"]["music_metric"]["neighbours"] >= 1  # the build records its choice
    resign(d, rating=dict(m["rating"], music_metric=dict(m["rating"]["music_metric"], neighbours=neighbours)))
    with pytest.raises(PackError, match="invalid"):
        load_pack(d, host())


class Boom:
    def __reduce__(self):
        return (os.system, (f"touch {os.environ.get('DANCEKIT_BOOM', '/tmp/dancekit-boom')}",))


def test_pickled_model_is_refused_without_unpickling(small_pack, tmp_path, monkeypatch):
    d = copy_pack(small_pack[0], tmp_path)
    flag = tmp_path / "unpickled"
    monkeypatch.setenv("DANCEKIT_BOOM", str(flag))
    blob = pickle.dumps(Boom())
    (d / "model.npz").write_bytes(blob)
    resign(d)  # even with the manifest re-signed to match, the pickle is refused
    with pytest.raises(PackError, match="pickle"):
        load_pack(d, host())
    assert not flag.exists()


def test_discovery_and_cli(small_pack, tmp_path, monkeypatch, capsys):
    out, _ = small_pack
    monkeypatch.setenv("DANCEKIT_PACKS", str(out.parent))
    assert find_pack("waltz-mini") == out
    assert any(p["name"] == "waltz-mini" for p in list_packs())
    assert main(["packs", "--json"]) == 0
    listed = json.loads(capsys.readouterr().out)
    assert any(p["name"] == "waltz-mini" for p in listed["packs"])
    assert main(["pack", "info", "waltz-mini", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    jsonschema.validate({k: v for k, v in info.items() if k != "path"}, load_schema("pack.schema.json"))
    from dancekit.descriptors import BEAT_WEIGHT

    assert info["rating"]["beat_weight"] == BEAT_WEIGHT and "bas_needed" not in info["rating"]["balance"]
    assert info["rating"]["beat_weight_rule"] == "fixed"
    assert main(["pack", "info", "no-such"]) == 2
    assert "unknown pack" in capsys.readouterr().err


def test_auto_beat_weight_is_the_smallest_whose_heldout_dances_land_on_the_beats(small_pack, tmp_path, capsys):
    """--beat-weight auto (the default): the balance's grid is the fixed build's (same lambda,
    successor cost and music weight), then the smallest beat weight whose held-out dances,
    assembled, exceed their dancers' BAS by BEAT_MARGIN (else the best aligned) among those that dance no more
    than BEAT_TOLERANCE further from them than the fixed weight; pack info shows both BAS."""
    from dancekit.balance import BEAT_MARGIN, BEAT_TOLERANCE, BEAT_WEIGHT_GRID
    from dancekit.build import build_pack

    fixed, _ = small_pack
    root = data_dir("tang2018")
    out = tmp_path / "auto"
    build_pack([root / "DANCE_W_10", root / "DANCE_W_23"], "waltz", out, learner="ridge", seed=3)  # the default
    a, f = load_pack(out, host()).manifest["rating"], load_pack(fixed, host()).manifest["rating"]
    assert {k: a[k] for k in ("lambda", "successor_cost", "music_weight")} == \
        {k: f[k] for k in ("lambda", "successor_cost", "music_weight")}
    assert a["beat_weight_rule"] == "auto" and f["beat_weight_rule"] == "fixed"
    b = a["balance"]
    tried = [x for x in b["table"] if "bas" in x]
    assert tried and {x["beat_weight"] for x in tried} <= set(BEAT_WEIGHT_GRID) and 0 < b["bas_needed"] < 1
    at_fixed = [x["W"] for x in b["table"] if x["beat_weight"] == f["beat_weight"] and x["lambda"] == a["lambda"]
                and x["music_weight"] == a["music_weight"] and x["successor_cost_rel"] == b["successor_cost_rel"]]
    assert len(at_fixed) == 1 and all(x["W"] <= at_fixed[0] * (1 + BEAT_TOLERANCE) + 1e-5 for x in tried)
    landing = sorted(x["beat_weight"] for x in tried if x["bas"] >= b["bas_needed"])
    assert a["beat_weight"] == (landing[0] if landing else max(tried, key=lambda x: x["bas"])["beat_weight"])
    assert main(["pack", "info", str(out)]) == 0
    assert b["bas_needed"] == pytest.approx(b["bas_dancers"] * (1 + BEAT_MARGIN), abs=2e-5)
    out_text = capsys.readouterr().out
    assert (f"their dances' BAS {b['bas']} against their dancers' {b['bas_dancers']} "
            f"(needed {b['bas_needed']})") in out_text
    for bad in ("often", "-0.1", "nan", "2"):
        assert main(["build-pack", str(root / "DANCE_W_10"), "--genre", "waltz", "--out", str(tmp_path / "x"),
                     "--beat-weight", bad]) == 2
        assert "--beat-weight must be 'auto' (the default) or a number" in capsys.readouterr().err
        assert not (tmp_path / "x").exists()


def test_cached_analysis_equals_fresh(tmp_path, monkeypatch):
    from dancekit.corpus import analyse_path

    monkeypatch.setenv("DANCEKIT_CACHE", str(tmp_path / "cache"))
    take = data_dir("tang2018", "DANCE_W_23")
    monkeypatch.chdir(take.parent)
    fresh = analyse_path(Path(take.name), host())[0]  # a relative path ...
    monkeypatch.chdir(tmp_path)
    cached = analyse_path(take, host())[0]  # ... read back from another folder
    assert any((tmp_path / "cache").rglob("*.npz"))
    assert Path(cached.info["audio_file"]).is_file() and Path(cached.source).is_dir()
    np.testing.assert_array_equal(fresh.motion.rotations, cached.motion.rotations)
    np.testing.assert_array_equal(fresh.motion.skeleton.offsets, cached.motion.skeleton.offsets)
    np.testing.assert_array_equal(fresh.segment_frames, cached.segment_frames)
    np.testing.assert_array_equal(fresh.music_raw, cached.music_raw)
    assert fresh.info == cached.info


def test_resigned_pack_with_bad_arrays_is_refused(small_pack, tmp_path):
    from dancekit.pack_arrays import write_npz

    d = copy_pack(small_pack[0], tmp_path)
    with np.load(d / "graph.npz") as z:
        g = {k: z[k] for k in z.files}
    g["nodes"] = g["nodes"] + 100000
    write_npz(d / "graph.npz", g)
    resign(d)
    with pytest.raises(PackError, match="graph nodes"):
        load_pack(d, host())


@pytest.mark.parametrize("part, key, change, message", [
    ("graph", "nodes", lambda a: a.astype(np.float64), "not integer indices"),
    ("library", "segment_frames", lambda a: a[:, 0], "segment frames"),
    ("library", "segment_frames", lambda a: a + 1e6, "past the end of their takes"),
    ("library", "rotations", lambda a: np.where(np.arange(a.shape[0])[:, None, None] == 5, np.nan, a), "NaN"),
    ("library", "rotations", lambda a: a * 2.0, "unit quaternions"),
    ("graph", "costs", lambda a: np.where(np.eye(len(a), dtype=bool), -1.0, a).astype(a.dtype), "negative"),
    ("features", "music_metric", lambda a: -a, "music metric"),
    ("features", "music_metric", lambda a: a[:5], "music metric"),
])
def test_resigned_pack_with_bad_array_content_is_refused(small_pack, tmp_path, part, key, change, message):
    from dancekit.pack_arrays import write_npz

    d = copy_pack(small_pack[0], tmp_path)
    with np.load(d / f"{part}.npz") as z:
        arrays = {k: z[k] for k in z.files}
    arrays[key] = change(arrays[key])
    write_npz(d / f"{part}.npz", arrays)
    resign(d)
    with pytest.raises(PackError, match=message):
        load_pack(d, host())


@pytest.mark.parametrize("part, edit, message", [
    ("library", lambda a: a.pop("segment_take"), "library.npz lacks 'segment_take'"),
    ("graph", lambda a: a.update(script=np.zeros(3)), "does not know \\(script\\)"),
    ("features", lambda a: a.update(motion_features_v2=a["motion_features"]), "does not know"),
    ("graph", lambda a: a.update(edge_costs=np.zeros(len(a["edge_sources"]), np.float32)), "as well"),
])
def test_resigned_pack_with_missing_or_unknown_arrays_is_refused(small_pack, tmp_path, part, edit, message):
    """The pack's files hold exactly the arrays the format names (:mod:`dancekit.pack_arrays`)."""
    from dancekit.pack_arrays import write_npz

    d = copy_pack(small_pack[0], tmp_path)
    with np.load(d / f"{part}.npz") as z:
        arrays = {k: z[k] for k in z.files}
    edit(arrays)
    write_npz(d / f"{part}.npz", arrays)
    resign(d)
    with pytest.raises(PackError, match=message):
        load_pack(d, host())


def test_a_pack_from_before_the_music_context_loads_and_scores(small_pack, tmp_path):
    """Packs whose manifest has no ``rating.music_context`` (38-wide reference music) score
    with the segment's own music; a width that disagrees with the manifest is refused."""
    from dancekit.pack_arrays import write_npz
    from dancekit.score import music_descriptors, pack_scores

    d = copy_pack(small_pack[0], tmp_path)
    m = json.loads((d / "pack.json").read_text())
    assert m["rating"]["music_context"] == 1
    with np.load(d / "features.npz") as z:
        f = {k: z[k] for k in z.files}
    assert f["reference_music"].shape[1] == 76
    f["reference_music"], f["music_metric"] = f["reference_music"][:, :38], f["music_metric"][:38]
    write_npz(d / "features.npz", f)
    resign(d)  # the manifest still says 1
    with pytest.raises(PackError, match="reference distances or reference music"):
        load_pack(d, host())
    resign(d, rating={k: v for k, v in m["rating"].items() if k != "music_context"})
    pack = load_pack(d, host())
    rng = np.random.default_rng(0)
    raw = rng.uniform(0, 1, size=(8, 6, 38))
    bounds = np.stack([np.arange(8) * 2.0, np.arange(1, 9) * 2.0], axis=1)
    R = pack_scores(pack, pack.graph.nodes, raw, music_descriptors(raw, bounds, unit=pack.manifest["unit"]))
    assert R.shape == (8, pack.n_segments) and np.isfinite(R).all() and R.std() > 0


def test_pack_arrays_round_trip_by_name(small_pack):
    """Loaded arrays are named, in their stored dtypes, and write back to the same members."""
    from dancekit.pack_arrays import LibraryArrays, GraphArrays, read_npz

    from dancekit.feature.music import MUSIC_FEATURE_NAMES
    from dancekit.pack_arrays import N_MUSIC_FEATURES, FeatureArrays

    assert N_MUSIC_FEATURES == len(MUSIC_FEATURE_NAMES)
    pack = load_pack(small_pack[0], host())
    assert isinstance(pack.library, LibraryArrays) and isinstance(pack.graph, GraphArrays)
    for part, cls in ((pack.library, LibraryArrays), (pack.features, FeatureArrays), (pack.graph, GraphArrays)):
        for k, v in part.to_arrays().items():  # what load_pack hands out is in the format's dtypes
            assert getattr(part, k).dtype == np.dtype(cls.DTYPES[k]), (cls.__name__, k)
    assert pack.graph.kind == "dense" and pack.graph.n_nodes == pack.n_segments
    on_disk = read_npz(small_pack[0] / "library.npz")
    again = pack.library.to_arrays()
    assert set(on_disk) == set(again)
    for k in on_disk:
        np.testing.assert_array_equal(on_disk[k], again[k])
        assert on_disk[k].dtype == again[k].dtype
    nxt = pack.successor_nodes()
    assert nxt.shape == (pack.n_segments,) and (nxt >= 0).mean() > 0.5


def test_edited_manifest_fails_on_its_digest_and_resigned_edits_on_their_meaning(small_pack, tmp_path):
    d = copy_pack(small_pack[0], tmp_path)
    m = json.loads((d / "pack.json").read_text())
    assert len(m["digest"]) == 64
    for edit in ({"takes": m["takes"][:1]}, {"description": "mine"}):
        (d / "pack.json").write_text(json.dumps(dict(m, **edit)))
        with pytest.raises(PackIntegrityError, match="digest does not match"):
            load_pack(d, host())
    resign(d, takes=m["takes"][:1])  # the tool's own signature over a cut takes list
    with pytest.raises(PackError, match="lists 1 takes but the library holds 2"):
        load_pack(d, host())
    names = m["rig"]["skeleton"]["names"]
    resign(d, takes=m["takes"], rig=dict(m["rig"], skeleton=dict(m["rig"]["skeleton"], names=names[:-1])))
    with pytest.raises(PackError, match="do not agree"):
        load_pack(d, host())
    t0 = dict(m["takes"][0], name=m["takes"][1]["name"])
    resign(d, rig=m["rig"], takes=[t0] + m["takes"][1:])
    with pytest.raises(PackError, match="share a name"):
        load_pack(d, host())
    resign(d, takes=m["takes"])
    assert load_pack(d, host()).n_segments > 0  # the tool's re-signing of the original loads again


def test_symlinks_extra_files_and_zip_bombs_are_refused(small_pack, tmp_path, monkeypatch):
    import zipfile

    d = copy_pack(small_pack[0], tmp_path)
    (d / "notes.txt").write_text("hi")
    with pytest.raises(PackIntegrityError, match="not part of a pack"):
        load_pack(d, host())
    (d / "notes.txt").unlink()
    outside = tmp_path / "outside.npz"
    (d / "model.npz").rename(outside)
    (d / "model.npz").symlink_to(outside)
    with pytest.raises(PackIntegrityError, match="symbolic link"):
        load_pack(d, host())
    (d / "model.npz").unlink()
    outside.rename(d / "model.npz")
    # a member that would unpack to more than the limit is refused before it is read
    monkeypatch.setenv("DANCEKIT_MAX_PACK_BYTES", str(1 << 16))
    with pytest.raises(PackError, match="over the limit"):
        load_pack(d, host())
    monkeypatch.delenv("DANCEKIT_MAX_PACK_BYTES")
    with zipfile.ZipFile(d / "model.npz", "a") as zf:
        zf.writestr("payload.py", "print('hi')")
    resign(d)
    with pytest.raises(PackIntegrityError, match="members other than"):
        load_pack(d, host())


def test_bad_out_fails_before_any_work(tmp_path):
    from dancekit.build import build_pack
    from dancekit.errors import ArgumentError

    f = tmp_path / "afile"
    f.write_text("x")
    with pytest.raises(ArgumentError, match="not a folder"):
        build_pack([tmp_path / "nonexistent-take"], "waltz", f)
    busy = tmp_path / "busy"
    busy.mkdir()
    (busy / "notes.txt").write_text("mine")
    with pytest.raises(ArgumentError, match="not a pack"):
        build_pack([tmp_path / "nonexistent-take"], "waltz", busy)
    with pytest.raises(ArgumentError, match="pack name"):
        build_pack([tmp_path / "nonexistent-take"], "waltz", tmp_path / "my pack")


def test_bad_min_motion_fails_before_any_work(tmp_path, capsys):
    out = tmp_path / "p"
    code = main(["build-pack", str(tmp_path), "--genre", "waltz", "--out", str(out), "--min-motion", "1.5"])
    err = capsys.readouterr().err
    assert code == 2 and "--min-motion" in err and len(err.strip().splitlines()) == 1, err
    assert not out.exists()


def test_paper_rating_stays_selectable(tmp_path):
    """The paper-faithful rating (correlation coefficients, mRMR, learner) still builds and scores."""
    from dancekit.build import build_pack
    from dancekit.score import pack_scores

    root = data_dir("tang2018")
    out = tmp_path / "paper"
    with pytest.warns(UserWarning, match="--beat-weight auto: no held-out takes"):  # the paper rating has no beat term
        summary = build_pack([root / "DANCE_W_10", root / "DANCE_W_23"], "waltz", out, learner="ridge", seed=3,
                             rating="paper", beat_weight="auto")
    import warnings

    with warnings.catch_warnings(record=True) as caught:  # the default auto falls back without a word
        warnings.simplefilter("always")
        build_pack([root / "DANCE_W_10", root / "DANCE_W_23"], "waltz", tmp_path / "paper-default",
                   learner="ridge", seed=3, rating="paper")
    assert not [w for w in caught if "--beat-weight" in str(w.message)]
    assert json.loads((tmp_path / "paper-default" / "pack.json").read_text())["rating"]["kind"] == "paper"
    m = json.loads((out / "pack.json").read_text())
    assert m["rating"]["kind"] == "paper" and len(m["selected_coefficients"]) == summary["selected_coefficients"] >= 1
    pack = load_pack(out, host())
    nodes = pack.graph.nodes[:20]
    music = np.full((5, 6, 38), 0.5, dtype=np.float32)  # normalised music features
    R = pack_scores(pack, nodes, music)
    assert R.shape == (5, 20) and np.isfinite(R).all()



def test_one_take_asks_for_another_or_the_paper_rating(tmp_path, capsys):
    """The descriptor rating rates a take against the other takes: with one take there are
    none, and build-pack says so (exit 2, no pack) instead of failing inside the learner."""
    out = tmp_path / "one"
    rc = main(["build-pack", str(data_dir("tang2018") / "DANCE_W_20"), "--genre", "waltz", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and not out.exists()
    assert "only one take was given (DANCE_W_20)" in err and "--rating paper" in err and "--motion-only" in err


def test_analysis_cache_key_follows_the_importer_that_read_the_take(tmp_path):
    """The cache key covers the importer's own code: another importer (or another version
    of its module) gives another key; the same one gives the same key."""
    from dancekit import corpus

    take = tmp_path / "take.bvh"
    take.write_text("HIERARCHY\n")
    bvh, tang = host().get("importer", "bvh"), host().get("importer", "tang")
    key = corpus._source_key(take, {"unit": "beat"}, bvh)
    assert key == corpus._source_key(take, {"unit": "beat"}, bvh)
    assert key != corpus._source_key(take, {"unit": "beat"}, tang)
    corpus._module_digest.cache_clear()
    real = corpus._module_digest
    try:
        corpus._module_digest = lambda module: "edited"
        assert key != corpus._source_key(take, {"unit": "beat"}, bvh)
    finally:
        corpus._module_digest = real


def test_shipped_pack_schema_is_a_valid_schema():
    """Loading validates against a cached validator that no longer re-checks the schema."""
    import jsonschema

    from dancekit.resources import load_schema, schema_validator

    schema = load_schema("pack.schema.json")
    jsonschema.validators.validator_for(schema).check_schema(schema)
    assert schema_validator("pack.schema.json") is schema_validator("pack.schema.json")


def test_two_takes_choose_their_balance_by_holding_out_each(tmp_path):
    """Two takes are enough to cross-validate the balance, each held out against the other;
    without it the pack fell back to the default lambda and replayed its takes (eval of 3
    cha-cha takes, 2 per fold: take replay 0.965)."""
    from dancekit.balance import LAMBDA_GRID, MAX_REPLAY
    from dancekit.build import build_pack

    root = data_dir("tang2018")
    out = tmp_path / "two"
    build_pack([root / "DANCE_C_2", root / "DANCE_C_4"], "cha-cha", out, seed=0)
    b = json.loads((out / "pack.json").read_text())["rating"]["balance"]
    assert b["heldout_takes"] == [0, 1] and b["heldout_fit_with_motion"] == [0, 1]
    assert set(b["heldout_spearman"]) == {"0", "1"} and min(b["heldout_spearman"].values()) > 0.3
    r = json.loads((out / "pack.json").read_text())["rating"]
    chosen = [row for row in b["table"] if row["lambda"] == r["lambda"]
              and row["successor_cost_rel"] == b["successor_cost_rel"] and row["music_weight"] == r["music_weight"]]
    assert r["lambda"] in LAMBDA_GRID and chosen and chosen[0]["replay"] <= MAX_REPLAY


def test_one_take_with_music_and_a_motion_only_take_builds(tmp_path):
    """The descriptor rating rates one take's music against the other takes' motion, so a
    motion-only take is enough of an other; the motion-only take's music is never read."""
    from dancekit.build import build_pack

    root = data_dir("tang2018")
    out = tmp_path / "mo"
    summary = build_pack([root / "DANCE_W_20"], "waltz", out, motion_only=(root / "DANCE_W_23",), seed=0)
    assert summary["music_takes"] == 1 and summary["motion_only_takes"] == ["DANCE_W_23"]
    m = json.loads((out / "pack.json").read_text())
    assert [t["name"] for t in m["takes"]] == ["DANCE_W_20", "DANCE_W_23"]
    assert m["training"]["references"] == summary["pairs"]  # only W_20's music is a reference


def test_rank_objective_builds_a_rating_that_ranks_the_candidates_of_a_music_segment(small_pack, tmp_path):
    """``--objective rank`` fits how the candidates for one music segment differ: the pack
    says so, its coefficients are not the label fit's, and on the objective's own targets
    it beats the constant predictor under take-grouped cross-validation."""
    from dancekit.build import build_pack

    label_dir, _ = small_pack
    root = data_dir("tang2018")
    out = tmp_path / "rank"
    build_pack([root / "DANCE_W_10", root / "DANCE_W_23"], "waltz", out, learner="ridge", seed=3, objective="rank")
    m = json.loads((out / "pack.json").read_text())
    jsonschema.validate(m, load_schema("pack.schema.json"))
    assert m["rating"]["objective"] == "rank" and "objective" not in m["training"]  # recorded once
    assert json.loads((label_dir / "pack.json").read_text())["rating"]["objective"] == "label"
    assert m["accuracy"]["ridge"] > m["accuracy"]["constant"], m["accuracy"]
    rank, label = load_pack(out, host()).model, load_pack(label_dir, host()).model
    assert not np.allclose(rank.coef_, label.coef_)
    assert main(["pack", "info", str(out)]) == 0
