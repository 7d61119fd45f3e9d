"""dancekit eval: metrics on known answers, methods' paths, and a small real-data run."""
from __future__ import annotations

import json
import types

import numpy as np
import pytest

from dancekit import alignment as al
from dancekit import evaluate as ev
from dancekit import methods as me
from tests.datapaths import data_dir
from dancekit.plugins import host

FPS = 30.0


# -- metrics on known answers ------------------------------------------------------
def beat_motion(period_s: float, seconds: float, fps: float = FPS) -> np.ndarray:
    """One joint whose speed is ``1 - cos(2 pi t / period)``: minima exactly at t = k period."""
    t = np.arange(int(seconds * fps)) / fps
    x = t - period_s / (2 * np.pi) * np.sin(2 * np.pi * t / period_s)
    pos = np.zeros((len(t), 1, 3))
    pos[:, 0, 0] = x
    return pos


def test_bas_is_one_on_beats_and_lower_when_shifted():
    period = 0.6
    pos = beat_motion(period, 12.0)
    beats = np.arange(1, 20) * period  # 0.6 .. 11.4 s
    mb = al.motion_beats(pos, FPS)
    assert al.beat_alignment(beats, mb) > 0.95
    assert al.beat_alignment(mb[(mb > 0.3) & (mb < 11.5)], beats) > 0.95  # FACT direction
    shifted = al.beat_alignment(beats + 0.05, mb)
    assert abs(shifted - np.exp(-0.5)) < 0.1  # one sigma off
    assert al.beat_alignment(beats + period / 2, mb) < 0.01


def test_beat_alignment_matches_brute_force():
    rng = np.random.default_rng(3)
    ref, other = np.sort(rng.uniform(0, 10, 40)), np.sort(rng.uniform(0, 10, 25))
    brute = np.mean([np.exp(-np.min((other - r) ** 2) / (2 * al.BAS_SIGMA_S ** 2)) for r in ref])
    assert al.beat_alignment(ref, other) == pytest.approx(brute, rel=1e-12)
    assert al.beat_alignment(ref, []) == 0.0


def test_foot_skating_planted_sliding_lifted():
    n = 60
    planted = np.zeros((n, 1, 3))
    assert ev.foot_skating_ratio(planted, FPS) == 0.0
    sliding = np.zeros((n, 1, 3))
    sliding[:, 0, 0] = np.arange(n) * 0.5 / FPS  # 0.5 m/s on the floor
    assert ev.foot_skating_ratio(sliding, FPS) == 1.0
    lifted = sliding.copy()
    lifted[:, 0, 1] = 0.2  # in the air: not in contact
    assert ev.foot_skating_ratio(lifted, FPS) == 0.0
    slow = np.zeros((n, 1, 3))
    slow[:, 0, 2] = np.arange(n) * 0.05 / FPS  # below the 0.1 m/s slide threshold
    assert ev.foot_skating_ratio(slow, FPS) == 0.0
    both = np.concatenate([planted, sliding], axis=1)
    assert ev.foot_skating_ratio(both, FPS) == pytest.approx(0.5)


def test_gap_closed_coverage_diversity():
    assert ev.gap_closed(0.2, 0.5, 0.2) == 1.0
    assert ev.gap_closed(0.5, 0.5, 0.2) == 0.0
    assert ev.gap_closed(0.35, 0.5, 0.2) == pytest.approx(0.5)
    assert np.isnan(ev.gap_closed(0.3, 0.4, 0.4))
    assert ev.coverage(np.array([0, 1, 1, 3]), 8) == 0.375
    assert ev.coverage([np.array([0, 1]), np.array([1, 2])], 4) == 0.75
    assert ev.diversity(np.ones((4, 3))) == 0.0
    # two dances standardised to -1 and +1 on one feature are 2 apart
    assert ev.diversity(np.array([[0.0, 5.0], [2.0, 5.0]])) == pytest.approx(2.0)
    X = np.random.default_rng(0).normal(size=(5, 3))
    Z = (X - X.mean(0)) / X.std(0)
    brute = np.mean([np.linalg.norm(Z[i] - Z[j]) for i in range(5) for j in range(i + 1, 5)])
    assert ev.diversity(X) == pytest.approx(brute)


def test_seam_figures_and_spearman():
    pos = np.zeros((50, 2, 3))
    pos[25:, 0, 0] = 0.1  # a jump at frame 25: a huge acceleration there
    f = ev.seam_figures(pos, FPS, np.array([10, 25]), reference_p99=1.0)
    assert f["seam_over_p99"] == 0.5
    a = np.random.default_rng(1).normal(size=(4, 9))
    assert ev.row_spearman(a, a * 3 + 1) == pytest.approx(1.0)
    assert ev.row_spearman(a, -a) == pytest.approx(-1.0)
    assert ev.paired_wilcoxon([1, 2, 3], [1, 2, 3]) is None
    x = np.arange(10.0)
    assert ev.paired_wilcoxon(x, x + 1 + 0.01 * x) < 0.01


# -- methods on a synthetic graph -------------------------------------------------
def synthetic_context(n=30, w=40, seed=0):
    rng = np.random.default_rng(seed)
    T = rng.uniform(0.5, 3.0, size=(w, w)).astype(np.float32)
    keep = T < 1.2
    np.fill_diagonal(keep, False)
    keep[np.arange(w), (np.arange(w) + 1) % w] = True  # strongly connected
    src, dst = np.nonzero(keep)
    from dancekit.pack_arrays import GraphArrays

    pack = types.SimpleNamespace(graph=GraphArrays(nodes=np.arange(w), costs=T, edge_sources=src, edge_targets=dst),
                                 manifest={"fps": FPS})
    bounds = np.stack([np.arange(n) * 0.6, np.arange(1, n + 1) * 0.6], axis=1)

    return me.ChoreographyContext(pack, bounds, np.zeros((n, 6, 38)), seed=seed, lam=0.6,
                                  solver=host().get("solver", "cpu")), keep


def test_random_walk_respects_kept_edges_and_seed():
    ctx, keep = synthetic_context()
    path = me.RandomWalkMethod().choose(ctx)
    assert path.shape == (ctx.n,) and path.min() >= 0 and path.max() < ctx.w
    assert keep[path[:-1], path[1:]].all()
    again = me.RandomWalkMethod().choose(synthetic_context()[0])
    assert np.array_equal(path, again)
    other = me.RandomWalkMethod().choose(synthetic_context(seed=1)[0])
    assert not np.array_equal(path, other)


def test_sms_picks_among_the_cheapest_one_percent():
    ctx, _ = synthetic_context(w=300)
    path = me.SmoothestMethod().choose(ctx)
    T = ctx.costs.astype(float).copy()
    np.fill_diagonal(T, np.inf)
    k = int(np.ceil(0.01 * (ctx.w - 1)))  # 3 of 299
    kth = np.sort(T, axis=1)[:, k - 1]
    step = T[path[:-1], path[1:]]
    assert (step <= kth[path[:-1]]).all()
    assert (path[:-1] != path[1:]).all()


def test_rhythm_matches_intensity_ranks_without_smoothness():
    ctx, _ = synthetic_context(n=5, w=5)
    ctx.lam = 0.0
    ctx.g = None
    ctx.__dict__["music_intensity"] = np.array([0.0, 0.25, 0.5, 0.75, 1.0])
    ctx.__dict__["motion_intensity"] = np.array([3.0, 1.0, 5.0, 2.0, 4.0])  # ranks 2, 0, 4, 1, 3
    ctx.__dict__["motion_beat_alignment"] = np.ones(5)
    path = me.RhythmMethod().choose(ctx)
    assert path.tolist() == [1, 3, 0, 4, 2]
    # poor beat alignment makes a segment lose
    ctx2, _ = synthetic_context(n=5, w=5)
    ctx2.lam, ctx2.g = 0.0, None
    ctx2.__dict__.update(music_intensity=np.array([0.0, 0.25, 0.5, 0.75, 1.0]),
                         motion_intensity=np.array([3.0, 1.0, 5.0, 2.0, 4.0]),
                         motion_beat_alignment=np.array([1, 0, 1, 1, 1.0]))
    assert me.RhythmMethod().choose(ctx2)[0] != 1


def test_oracle_is_argmin_of_capture_distances():
    ctx, _ = synthetic_context(n=6, w=10)
    D = np.random.default_rng(2).uniform(size=(6, 10))
    ctx.__dict__["capture_distances"] = D
    assert np.array_equal(me.OracleMethod().choose(ctx), D.argmin(1))
    bare, _ = synthetic_context(n=6, w=10)
    with pytest.raises(Exception, match="captured dance"):
        me.OracleMethod().choose(bare)


def test_plugin_registers_every_method():
    from dancekit.plugins import PluginHost
    import dancekit_plugins.methods as plugin

    h = PluginHost(entry_points=[], extra_plugins=[("methods", plugin)])
    got = h.providers("method")
    assert set(got) == {"dancekit", "sms", "rhythm", "random", "oracle"}
    assert all(hasattr(m, "choose") for m in got.values())
    names = [m.name for m in ev.resolve_methods("dancekit,sms", host())]
    assert names == ["dancekit", "sms", "random", "oracle"]
    with pytest.raises(Exception, match="unknown method"):
        ev.resolve_methods(["nope"], host())


def test_answer_references_only_with_a_known_answer():
    names = [m.name for m in ev.resolve_methods("dancekit", host(), known_answer=True)]
    assert names == ["dancekit", "random", "oracle", "family_oracle", "section_oracle"]
    ctx = me.ChoreographyContext(pack=None, bounds=np.zeros((2, 2)), music_features=np.zeros((2, 6, 38)))
    with pytest.raises(Exception, match="--starter"):
        me.FamilyOracleMethod().choose(ctx)


@pytest.mark.slow
def test_starter_known_answer_is_learned():
    """The whole chain on generated songs whose choreography is known: the
    family the music asks for is chosen well above chance, ours closes a good
    part of the gap, and a choice that knows what the music decides reaches
    the oracle."""
    from dancekit.starter.choreographer import beat_families, starter_takes

    takes = starter_takes(n_songs=4, seconds=30, seed=0)
    for tk in takes:
        tk.report["time_mapping_known"] = True
    known = {tk.name: beat_families(tk.report) for tk in takes}
    res = ev.evaluate(takes, "starter", ["dancekit"], known=known, walks=3)
    s = res["summary"]
    assert s["family_oracle"]["family_match"]["mean"] > 0.9  # it knows the family; the DP keeps it
    ours = s["dancekit"]
    assert ours["family_match"]["mean"] > ours["family_chance"]["mean"] + 0.1
    assert ours["G"]["mean"] > 0.2  # three training songs a fold: 0.26 (0.27 before lambda 1.0); twelve: 0.78
    # the section oracle knows what the music decides (section, bar cue, beat in the bar), which
    # decides the script's move: about the oracle's choice
    assert s["section_oracle"]["G"]["mean"] > 0.8
    assert all(f["music_metric"]["chosen"] in ("fitted", "euclidean") for f in res["per_song"])
    # each fold repeats what its pack's balance measured on the held-out takes when it chose
    for f in res["per_song"]:
        c = f["balance_choice"]
        assert set(c) <= set(ev.BALANCE_CHOICE_FIGURES) and c["heldout_W_m"] > 0
        assert c["intensity_corr_needed"] >= 0.1 and -1 <= c["intensity_corr"] <= 1
    assert "Ceiling of a choice from the music alone" in ev.format_table(res)


# -- real data: a pack of two waltz takes, a third held out ---------------------------
@pytest.fixture(scope="module")
def waltz_takes():
    root = data_dir("tang2018")
    return [root / f"DANCE_W_{k}" for k in (1, 3, 10, 23, 24)]


def test_real_waltz_evaluation(waltz_takes, tmp_path):
    from dancekit.build import build_pack
    from dancekit.corpus import analyse_path
    from dancekit.pack import load_pack
    from dancekit.solve import objective

    build_pack(waltz_takes[1:], "waltz", tmp_path / "pack")  # the default learner (ridge_nonneg)
    pack = load_pack(tmp_path / "pack", host())
    assert pack.manifest["learner"]["name"] == "ridge_nonneg" and np.all(pack.model.coef_ >= 0)
    held = analyse_path(waltz_takes[0], host(), genre="waltz")[0]
    methods = ev.resolve_methods(["dancekit", "sms", "rhythm"], host())
    figures, extras = ev.evaluate_song(pack, held, methods, seed=0, walks=3, solver=host().get("solver", "cpu"))
    ms = figures["methods"]
    assert ms["oracle"]["G"] == pytest.approx(1.0) and ms["random"]["G"] == pytest.approx(0.0)
    # the claim: on a song the pack never saw, ours is closer to the real dance than random walks
    assert ms["dancekit"]["G"] > 0.05, ms["dancekit"]
    assert ms["random"]["walks"] == 3 and ms["random"]["W_walk_std"] > 0
    ho = figures["heldout"]
    assert ho["spearman_learned_vs_dist"] > 0.3  # the learned rating ranks the library by the true Dist_m
    assert ho["accuracy_learned_eq2"] > ho["accuracy_constant"]  # and predicts the labels better than a constant
    assert ms["oracle"]["W"] < ms["random"]["W"]
    assert ms["oracle"]["choice_pct"] == 0.0
    for name, f in ms.items():
        assert 0 < f["coverage"] <= 1 and 0 <= f["bas"] <= 1 and 0 <= f["skating"] <= 1
        assert extras["paths"][name].shape == (figures["n_segments"],)
    assert figures["n_segments"] == len(held.segment_frames)
    # ours is optimal for its own objective: no other path scores lower
    bounds = al.music_bounds_of(held)
    ctx = me.ChoreographyContext(pack, bounds, ev._normalised_music(pack, held), held.music_raw,
                                 music_descriptors=ev.heldout_music_descriptors(held, bounds))
    own = [objective(ctx.scores, ctx.transitions, ctx.balance["lambda"], extras["paths"][n]) for n in ms
           if n != "random"]
    assert own[0] <= min(own) + 1e-3
    # graph-respecting random walk
    src, dst = pack.graph.edge_sources, pack.graph.edge_targets
    kept = set(zip(src.tolist(), dst.tolist()))
    p = extras["paths"]["random"]
    assert all((a, b) in kept for a, b in zip(p[:-1].tolist(), p[1:].tolist()))


def test_real_leave_one_out_table_and_plots(waltz_takes, tmp_path):
    result = ev.evaluate(waltz_takes, "waltz", ["dancekit", "sms"], folds=1, seed=0,
                         plots_dir=tmp_path / "plots", learner="ridge", landscape=True)
    json.dumps(result)  # JSON-able
    # the balance landscape solves the song as ours does: at the pack's own point it is ours' dance
    scape = result["per_song"][0]["balance_landscape"]
    own = scape["points"][scape["chosen_point"]]
    assert own["G"] == pytest.approx(scape["chosen"], abs=1e-9)
    bal = result["per_song"][0]["balance"]
    assert (own["lambda"], own["music_weight"]) == (bal["lambda"], bal["music_weight"])
    assert scape["best"] >= scape["chosen"] and scape["best"] >= scape["median"]
    assert scape["oracle_W"] < scape["random_W"] and len(scape["points"]) > 10
    assert "Balance landscape (1 songs" in ev.format_table(result)
    assert result["folds"] == 1 and len(result["per_song"]) == 1
    assert result["methods"] == ["dancekit", "sms", "random", "oracle"]
    table = ev.format_table(result)
    for name in result["methods"]:
        assert f"| {name}" in table
    assert "captured dance" in table
    assert {p.rsplit("/", 1)[-1] for p in result["plots"]} == {
        "w_per_song.png", "bas_per_method.png", "beat_timeline.png", "music_following.png", "intensity_timeline.png",
        "foot_height.png"}
    assert result["test_takes"] == [result["per_song"][0]["song"]]
    assert result["per_song"][0]["song"] not in result["per_song"][0]["train_takes"]
    for p in result["plots"]:
        assert open(p, "rb").read(8) == b"\x89PNG\r\n\x1a\n"
    assert "ridge" in result["learner_accuracy"]
    # issue 13: with the foot lock our feet stand on the floor and skate no more than the capture's
    ours, cap = result["per_song"][0]["methods"]["dancekit"], result["per_song"][0]["capture"]
    assert ours["skating"] <= cap["skating"] + 0.02
    assert abs(ours["float_m"]) < 0.02 and abs(cap["float_m"]) < 0.02
    assert ours["penetration_m"] < 0.005
    assert abs(ours["both_up"] - cap["both_up"]) < 0.10


def test_successor_share_counts_contiguous_steps_only():
    lib = types.SimpleNamespace(segment_take=np.array([0, 0, 0, 1, 1]),
                                segment_frames=np.array([[0, 10], [10, 20], [20, 30], [0, 10], [12, 20.0]]))
    # 0->1 and 1->2 play take 0 on; 2->3 changes take; 3->4 has a gap of 2 frames
    assert ev.successor_share(np.array([0, 1, 2, 3, 4]), lib) == pytest.approx(0.5)
    assert ev.successor_share(np.array([2, 1, 0]), lib) == 0.0


def test_random_walks_do_not_depend_on_the_other_methods_or_their_order():
    """Each method draws from its own generator (seed, walk, name): running sms first changes nothing."""
    ctx, _ = synthetic_context()
    alone = [me.RandomWalkMethod().choose(ctx) for ctx.walk in range(3)]
    ctx2, _ = synthetic_context()
    me.SmoothestMethod().choose(ctx2)
    after_sms = [me.RandomWalkMethod().choose(ctx2) for ctx2.walk in range(3)]
    for a, b in zip(alone, after_sms):
        np.testing.assert_array_equal(a, b)
    assert not np.array_equal(alone[0], alone[1])  # the walks are independent draws


def test_eval_refuses_a_bad_use_limit_before_any_work(tmp_path, capsys):
    """`eval --max-uses -2` exits 2 naming the option, writes nothing, and analyses no take
    (the folders given do not even exist)."""
    from dancekit.cli import main

    out = tmp_path / "o"
    missing = tmp_path / "no-such-take"
    missing.mkdir()
    code = main(["eval", str(missing), "--genre", "waltz", "--max-uses", "-2", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and "--max-uses" in err, err
    assert not out.exists()


def test_eval_over_seeds_reports_each_run_and_their_spread(tmp_path, capsys, monkeypatch):
    """``--seeds N`` runs the whole evaluation at seed, seed + 1, ...: each run's G is the
    one a single evaluation at that seed gives, the takes are analysed once for all the
    runs, and the table shows them."""
    from dancekit import corpus
    from dancekit.starter.choreographer import starter_takes

    takes = starter_takes(n_songs=3, seconds=20, seed=0)
    analysed = []
    real = corpus.analyse_take
    monkeypatch.setattr(corpus, "analyse_take", lambda tk, **kw: analysed.append(tk.name) or real(tk, **kw))
    res = ev.evaluate_seeds(takes, "starter", seeds=2, seed=4, methods=["dancekit"], walks=2)
    assert sorted(analysed) == sorted(tk.name for tk in takes)  # once each, not once per seed
    over = res["over_seeds"]
    assert over["seeds"] == [4, 5]
    again = ev.evaluate(takes, "starter", ["dancekit"], seed=5, walks=2)
    for m in ("dancekit", "random"):  # the second run is the evaluation at seed 5
        for f in ("W", "G"):
            assert over["methods"][m][f]["runs"][1] == pytest.approx(again["summary"][m][f]["mean"])
    assert over["methods"]["random"]["W"]["runs"][0] != over["methods"]["random"]["W"]["runs"][1]  # other walks
    line = [x for x in ev.format_table(res).splitlines() if x.startswith("Over seeds 4, 5")][0]
    assert "dancekit G" in line and "random G" not in line and "random W" in line
    from dancekit.cli import main
    from dancekit.errors import ArgumentError

    for bad in (0, 21, 1.5, True):
        with pytest.raises(ArgumentError, match="--seeds"):
            ev.check_seeds(bad)
    assert main(["eval", str(tmp_path), "--genre", "waltz", "--seeds", "0"]) == 2
    assert "--seeds" in capsys.readouterr().err


@pytest.mark.parametrize("take", ["DANCE_C_2", "DANCE_W_1"])
def test_the_capture_bas_build_and_inspect_report_is_evals(take):
    """One BAS: the take report's ``sync.bas`` (inspect, build-pack) is the capture BAS eval
    computes for the same take, and ``bas_raw`` the same measure under the raw clock."""
    from dancekit.corpus import analyse_path
    from dancekit.take import read_takes

    (a,) = analyse_path(data_dir("tang2018", take), host(), use_cache=False)
    s = a.info["sync"]
    (t,) = read_takes(data_dir("tang2018", take), host(), with_audio=False)
    assert s["bas_raw"] == pytest.approx(al.capture_bas(a.motion.positions, a.motion.fps, a.beat_times, 1.0,
                                                        float(t.time_offset), a.segment_frames), abs=1e-12)
    music_beats, _, c_beats, _ = al.capture_on_music(a, al.music_bounds_of(a), a.motion.fps)
    assert s["bas"] == pytest.approx(al.beat_alignment(music_beats, c_beats), abs=1e-12)
    raw = al.capture_bas(a.motion.positions, a.motion.fps, a.beat_times, 1.0, s["offset_s"] - 0.3,
                         a.segment_frames)
    assert raw != pytest.approx(s["bas"])  # a 0.3 s shift off the chosen clock scores differently
    assert 0 < s["bas_raw"] < 1 and 0 < s["bas"] < 1


def test_eval_refuses_an_unknown_rating_before_any_work(tmp_path, capsys, monkeypatch):
    """An unknown --rating is named, exit 2, before a take is read (it had reached the
    learner table as a KeyError); the paper's rating gets eval's own learner, the free ridge."""
    from dancekit.cli import main
    from dancekit.defaults import EVAL_LEARNERS
    from dancekit.errors import ArgumentError

    def no_analysis(*a, **k):
        raise AssertionError("takes were analysed before the arguments were checked")

    monkeypatch.setattr(ev, "analyse_path", no_analysis, raising=False)
    with pytest.raises(ArgumentError, match="--rating must be one of descriptors, paper"):
        ev.evaluate([data_dir("tang2018", "DANCE_W_1")], "waltz", rating="bogus")
    assert main(["eval", str(data_dir("tang2018", "DANCE_W_1")), "--genre", "waltz", "--rating", "bogus"]) == 2
    assert "--rating" in capsys.readouterr().err
    assert EVAL_LEARNERS == {"descriptors": "ridge_nonneg", "paper": "ridge"}
