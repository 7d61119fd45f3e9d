"""The built-in starter pack is what the pipeline makes from the starter material."""
import json

import numpy as np
import pytest

from dancekit.pack import load_pack
from dancekit.starter.pack import STARTER_DIR, build_starter_pack
from dancekit.plugins import host


@pytest.fixture(scope="module")
def rebuilt(tmp_path_factory):
    out = tmp_path_factory.mktemp("starter") / "starter"
    build_starter_pack(out)
    return out


def test_committed_pack_loads_and_is_small(capsys):
    pack = load_pack("starter", host())
    assert pack.path.resolve() == STARTER_DIR.resolve()
    total = sum(f.stat().st_size for f in STARTER_DIR.iterdir())
    assert total < 5 * 1024 * 1024
    assert pack.genre == "starter" and pack.n_segments > 100
    # Made from the project's own material only: every take is a generated starter take.
    takes = pack.manifest["takes"]
    assert len(takes) == 6
    assert all(t["name"].startswith("starter_") and t["source"] == t["name"] and t["genre"] == "starter"
               for t in takes)
    # the fixed beat weight, not build-pack's default: it rebuilds the same on every CPU
    from dancekit.defaults import DEFAULT_BEAT_WEIGHT

    rating = pack.manifest["rating"]
    assert rating["beat_weight_rule"] == "fixed" and rating["beat_weight"] == DEFAULT_BEAT_WEIGHT
    # the music distance whose neighbours ranked the held-out music better, by the margin (the bar cues)
    from dancekit.descriptors import METRIC_MARGIN

    mm = rating["music_metric"]
    assert mm["chosen"] == ("euclidean" if mm["euclidean"] > mm["fitted"] + METRIC_MARGIN else "fitted")
    assert (pack.features.music_metric == 1).all() == (mm["chosen"] == "euclidean")
    # and pack info says which
    from dancekit.cli import main

    # the number of music neighbours: 24 unless another count ranked better by the margin
    by = {int(k): q for k, q in mm["by_neighbours"].items()}
    best = max(by, key=by.get)
    assert mm["neighbours"] == (best if by[best] > by[24] + METRIC_MARGIN else 24)
    capsys.readouterr()
    assert main(["pack", "info", "starter"]) == 0
    out = capsys.readouterr().out
    assert f"music distance: {mm['chosen']}" in out and f"music neighbours: {mm['neighbours']} (" in out


def test_the_rating_uses_the_packs_number_of_music_neighbours():
    from dancekit.descriptors import NEIGHBOURS
    from dancekit.score import music_descriptors, pack_scores

    pack = load_pack("starter", host())
    k = pack.manifest["rating"]["music_metric"]["neighbours"]
    assert k != NEIGHBOURS  # the bar cues want fewer (the test below would not tell them apart)
    rng = np.random.default_rng(0)
    n = 16  # beats of random music, half a second each
    music = music_descriptors(rng.standard_normal((n, 6, 38)), np.c_[np.arange(n), np.arange(n) + 1.0] * 0.5)
    nodes = np.arange(50)  # graph nodes (the pack has more than 100)
    R = pack_scores(pack, nodes, None, music=music)
    pack.manifest["rating"]["music_metric"]["neighbours"] = NEIGHBOURS
    R24 = pack_scores(pack, nodes, None, music=music)
    assert R.shape == R24.shape == (n, len(nodes)) and not np.allclose(R, R24)


def test_rebuild_matches_the_committed_pack(rebuilt):
    a = json.loads((STARTER_DIR / "pack.json").read_text())
    b = json.loads((rebuilt / "pack.json").read_text())
    assert a["selected_coefficients"] == b["selected_coefficients"]
    assert a["graph"] == b["graph"]
    assert [t["name"] for t in a["takes"]] == [t["name"] for t in b["takes"]]
    committed, fresh = load_pack(STARTER_DIR, host()), load_pack(rebuilt, host())
    for part in ("library", "features", "graph"):
        A, B = getattr(committed, part).to_arrays(), getattr(fresh, part).to_arrays()
        assert set(A) == set(B)
        # features are unit-scale (standardised): another CPU's FFT and BLAS paths move them by
        # a few 1e-6 (seen: 3.8e-6 on an AVX-512 machine); any change of method moves them far more
        atol = 5e-5 if part == "features" else 1e-6
        for k in A:
            np.testing.assert_allclose(A[k], B[k], rtol=1e-5, atol=atol, err_msg=f"{part}:{k}")
    assert committed.manifest["rating"] == fresh.manifest["rating"]
    n_in = committed.model.n_features_in_
    assert n_in == fresh.model.n_features_in_
    X = np.random.default_rng(0).uniform(-1, 1, size=(200, n_in))
    np.testing.assert_allclose(committed.model.predict(X), fresh.model.predict(X), atol=1e-4)
