"""The music-to-motion link: the beat clock, the descriptor rating's parts, the eval's new figures."""
import types

import numpy as np
import pytest

from dancekit import evaluate as ev
from dancekit.cli import main, spread_multi_options
from dancekit.errors import ArgumentError
from dancekit.descriptors import (METRIC_MARGIN, NEIGHBOUR_CHOICES, NEIGHBOURS, music_neighbours, choose_music_metric, motion_prior, music_metric, neighbour_rank_quality,
                                  neighbour_weights, pair_descriptors, segment_bar_phase)
from dancekit.sync import beat_speed_profile, estimate_beat_sync
from tests.datapaths import data_dir


def _dancer(beat_times, fps, scale, offset, seconds):
    """Positions (F, 2, 3) of a 'dancer' who slows to a stop on every beat, on a clock (scale, offset)."""
    t = np.arange(int(seconds * fps)) / fps
    music_t = offset + scale * t
    # phase within the beat: speed ~ sin^2, zero on the beats
    idx = np.clip(np.searchsorted(beat_times, music_t) - 1, 0, len(beat_times) - 2)
    ph = (music_t - beat_times[idx]) / (beat_times[idx + 1] - beat_times[idx])
    speed = np.sin(np.pi * ph) ** 2 + 0.05
    x = np.cumsum(speed) / fps
    p = np.zeros((len(t), 2, 3))
    p[:, 0, 0] = x
    p[:, 1, 0] = x + 0.1
    p[:, 1, 1] = 1.0
    return p


@pytest.mark.parametrize("scale,offset", [(1.013, 2.30), (0.985, 1.70), (1.0, 2.0)])
def test_beat_clock_recovers_scale_and_offset(scale, offset):
    fps = 30.0
    rng = np.random.default_rng(1)
    beat_times = np.cumsum(np.full(200, 0.7) + rng.normal(0, 0.01, 200))  # a waltz-like, slightly uneven pulse
    pos = _dancer(beat_times, fps, scale, offset, 90.0)
    s = estimate_beat_sync(beat_speed_profile(pos, fps), fps, beat_times, initial_offset=2.0)
    assert s.scale == pytest.approx(scale, abs=0.001)
    assert s.offset == pytest.approx(offset, abs=0.02)
    assert not s.at_limit and s.confidence > 2.0


def test_beat_clock_on_a_dancer_without_pulse_has_low_confidence():
    fps = 30.0
    beat_times = np.arange(0, 120, 0.6)
    rng = np.random.default_rng(0)
    pos = np.cumsum(rng.normal(0, 0.01, size=(int(60 * fps), 3, 3)), axis=0)
    s = estimate_beat_sync(beat_speed_profile(pos, fps), fps, beat_times, initial_offset=1.0)
    rhythmic = _dancer(beat_times, fps, 1.0, 1.0, 60.0)
    good = estimate_beat_sync(beat_speed_profile(rhythmic, fps), fps, beat_times, initial_offset=1.0)
    assert s.confidence < good.confidence


def test_motion_prior_leaves_the_segments_own_take_out():
    D = np.array([[0.0, 1.0, 3.0],
                  [1.0, 0.0, 5.0],
                  [2.0, 4.0, 0.0]])
    take = np.array([0, 0, 1])
    # segment 0 (take 0): only reference 2 (take 1) counts -> 3; segment 2 (take 1): refs 0, 1 -> 3
    np.testing.assert_allclose(motion_prior(D, take, take), [3.0, 5.0, 3.0])


def test_pair_descriptors_and_bar_phase():
    phase = segment_bar_phase(np.array([0.0, 1.0, 2.0, 3.0]), np.arange(8.0), [1, 4, 7], 3)
    np.testing.assert_array_equal(phase, [2, 0, 1, 2])
    assert (segment_bar_phase(np.array([0.5]), np.arange(4.0), None, None) == -1).all()
    X = pair_descriptors(np.array([1.5, -0.5]), np.array([0.0, 1.0]), np.array([0.5, 1.0]), np.array([0, -1]),
                         np.array([1.0]), np.array([0.5]), np.array([1]), np.array([0, 0]), np.array([0, 1]),
                         neighbours_z=np.array([[0.2, 0.7]]))
    np.testing.assert_allclose(X, [[1.5, 1.0, 0.0, 1.0, 0.2], [-0.5, 0.0, np.log(2.0), 0.5, 0.7]])


class _TableOnly:
    """A learner with the same predict as ``model`` but no linear_coefficients (the table path)."""

    def __init__(self, model):
        self.predict = model.predict


@pytest.mark.parametrize("columns", [None, [0, 1, 2, 3, 4], [4, 1]])
def test_linear_rating_in_closed_form_equals_the_descriptor_table(columns):
    from dancekit.descriptors import descriptor_columns, descriptor_scores
    from dancekit_plugins.learners import RidgeLearner

    rng = np.random.default_rng(3)
    W, n = 157, 70  # n over one chunk of 64 rows
    use = descriptor_columns() if columns is None else np.array(columns)
    model = RidgeLearner(0.5).fit(rng.normal(size=(400, len(use))), rng.random(400))
    model.coef_ = model.coef_ + np.linspace(-0.3, 0.3, len(use))  # no zero coefficient by chance
    motion = {"prior_z": rng.normal(size=W), "intensity_rank": rng.random(W), "duration_s": rng.uniform(0.3, 2, W),
              "bar_phase": rng.integers(-1, 3, W), "beat_alignment": rng.random(W)}
    music = {"intensity_rank": rng.random(n), "duration_s": rng.uniform(0.3, 2, n), "bar_phase": rng.integers(-1, 3, n),
             "neighbours_z": rng.normal(size=(n, W))}
    kw = {"music_weight": 0.2, "beat_weight": 0.05, "columns": columns}
    closed = descriptor_scores(model, motion, music, **kw)
    table = descriptor_scores(_TableOnly(model), motion, music, **kw)
    assert closed.dtype == np.float32 and closed.shape == (n, W)
    assert 0.05 < (closed > 0).mean() and (closed < 1).mean() > 0.05  # not all clipped
    np.testing.assert_allclose(closed, table, atol=2e-7)
    # no intensity column but a music weight; no neighbours; no beat alignment; a column twice
    for cols, drop in (([0, 2, 3, 4], ()), ([1, 1, 3], ("neighbours_z",)), ([4, 2], ("beat_alignment",))):
        m = RidgeLearner(0.5).fit(rng.normal(size=(400, len(cols))), rng.random(400))
        mo = {k: v for k, v in motion.items() if k not in drop}
        mu = {k: v for k, v in music.items() if k not in drop}
        args = {"music_weight": 0.2, "beat_weight": 0.05, "columns": cols}
        np.testing.assert_allclose(descriptor_scores(m, mo, mu, **args),
                                   descriptor_scores(_TableOnly(m), mo, mu, **args), atol=2e-7)
    bad = dict(music, intensity_rank=np.where(np.arange(n) == 5, np.nan, music["intensity_rank"]))
    three = RidgeLearner(0.5).fit(rng.normal(size=(400, 3)), rng.random(400))
    for m in (model, _TableOnly(model)):  # both paths refuse it (the table's learner in its own words)
        with pytest.raises(ArgumentError, match="non-finite|NaN"):
            descriptor_scores(m, motion, bad, **kw)
    for m in (three, _TableOnly(three)):  # also where the NaN is only in the music-weight term
        with pytest.raises(ArgumentError, match="non-finite"):
            descriptor_scores(m, motion, bad, **dict(kw, columns=[0, 2, 3]))
    model.coef_ = np.zeros(len(use) + 1)
    with pytest.raises(ArgumentError, match="linear coefficients"):
        descriptor_scores(model, motion, music, **kw)


def test_neighbour_means_in_blocks_equal_one_product():
    from dancekit.descriptors import neighbour_means

    rng = np.random.default_rng(4)
    D = rng.random((50, 9)).astype(np.float32)
    nodes = rng.permutation(50)[:37]
    w = neighbour_weights(rng.random((6, 2)), rng.random((9, 2)), k=3)
    np.testing.assert_allclose(neighbour_means(w, D, nodes, block=8), w @ D[nodes].astype(float).T, rtol=1e-12)


def test_neighbour_weights_average_the_nearest_and_respect_exclusions():
    ref = np.array([[0.0], [1.0], [2.0], [10.0]])
    W = neighbour_weights(np.array([[0.1], [9.0]]), ref, k=2)
    np.testing.assert_allclose(W, [[0.5, 0.5, 0, 0], [0, 0, 0.5, 0.5]])
    W = neighbour_weights(np.array([[0.1]]), ref, k=2, exclude=np.array([[True, False, False, False]]))
    np.testing.assert_allclose(W, [[0, 0.5, 0.5, 0]])


def test_music_context_appends_the_mean_of_the_segments_around():
    from dancekit.descriptors import music_context

    v = np.arange(12, dtype=float).reshape(4, 3)  # 4 segments, 3 features
    c = music_context(v, 2)
    assert c.shape == (4, 9)
    np.testing.assert_array_equal(c[:, :3], v)
    np.testing.assert_array_equal(c[1, 3:6], 0.5 * (v[0] + v[2]))  # one either side
    np.testing.assert_array_equal(c[1, 6:], 0.5 * (v[0] + v[3]))   # two: the first stands in before the start
    np.testing.assert_array_equal(c[3, 3:6], 0.5 * (v[2] + v[3]))  # the last stands in after the end
    np.testing.assert_array_equal(music_context(v, 0), v)


def test_neighbour_rank_quality_sees_whether_the_music_tells_the_dance():
    """Dances decided by the music: the neighbours rank the library well; the same
    dances on music that tells nothing of them: only as well as the library's typical
    segments do (a random neighbour's dance is still nearer the typical ones)."""
    rng = np.random.default_rng(5)
    R, F = 240, 6
    x = rng.standard_normal((R, F))
    take = np.arange(R) % 4
    D = np.abs(x[:, None, 0] - x[None, :, 0]) + 0.5 * np.abs(x[:, None, 1] - x[None, :, 1])
    told = neighbour_rank_quality(x, D, take, take, np.ones(F), np.random.default_rng(0), counts=(8,))[8]
    mute = neighbour_rank_quality(rng.standard_normal((R, F)), D, take, take, np.ones(F), np.random.default_rng(0),
                                  counts=(8,))[8]
    assert told > 0.8 and told > mute + 0.3
    # a weight on the features that carry the dance ranks better than on those that do not
    assert neighbour_rank_quality(x, D, take, take, np.r_[1.0, 1.0, np.zeros(F - 2)], np.random.default_rng(0),
                                  counts=(8,))[8] \
        > neighbour_rank_quality(x, D, take, take, np.r_[0.0, 0.0, np.ones(F - 2)], np.random.default_rng(0),
                                 counts=(8,))[8] + 0.3
    # several counts at once give what each gives alone
    both = neighbour_rank_quality(x, D, take, take, np.ones(F), np.random.default_rng(0), counts=(4, 8))
    assert both[8] == told and both[4] == neighbour_rank_quality(x, D, take, take, np.ones(F),
                                                                 np.random.default_rng(0), counts=(4,))[4]


def test_choose_music_metric_keeps_the_distance_whose_neighbours_rank_better():
    rng = np.random.default_rng(4)
    R, F = 300, 8
    take = np.arange(R) % 6
    # the fit finds the two features that carry the dance
    x = rng.standard_normal((R, F))
    D = 0.2 + 0.5 * (x[:, None, 0] - x[None, :, 0]) ** 2 + 0.2 * (x[:, None, 3] - x[None, :, 3]) ** 2
    w, rep = choose_music_metric(x, D, np.arange(R), take, take, np.random.default_rng(0))
    assert rep["chosen"] == "fitted" and rep["fitted"] > rep["euclidean"]
    np.testing.assert_array_equal(w, music_metric(x, D, take, np.random.default_rng(0)))
    # a section heard loudly but noisily and a bar cue heard in three features: the fit weights the
    # section so heavily that its noise hides the cue from the neighbours; the plain distance does not
    sec, cue = rng.integers(0, 2, R), rng.integers(0, 6, R)
    codes = 2.0 * rng.standard_normal((6, 3))
    x = np.c_[3.0 * sec + 0.5 * rng.standard_normal(R), codes[cue] + 0.3 * rng.standard_normal((R, 3)),
              rng.standard_normal((R, 2))]
    D = 2.0 * (sec[:, None] != sec[None, :]) + 1.0 * (cue[:, None] != cue[None, :])
    w, rep = choose_music_metric(x, D, np.arange(R), take, take, np.random.default_rng(0), margin=0.0)
    assert rep["chosen"] == "euclidean" and rep["euclidean"] > rep["fitted"]
    np.testing.assert_array_equal(w, np.ones(x.shape[1]))
    # ... but only just: by less than the default margin, so the fit is kept
    assert rep["euclidean"] - rep["fitted"] < METRIC_MARGIN
    w, rep = choose_music_metric(x, D, np.arange(R), take, take, np.random.default_rng(0))
    assert rep["chosen"] == "fitted"
    np.testing.assert_array_equal(w, music_metric(x, D, take, np.random.default_rng(0)))


def test_choose_music_metric_takes_another_neighbour_count_only_where_it_ranks_better():
    rng = np.random.default_rng(7)
    R, F = 360, 4
    take = np.arange(R) % 6
    pos = rng.uniform(0.0, 1.0, R)  # where in the song the music is
    # a dance that turns ten times over the song, music that tells the position exactly: only
    # the nearest few neighbours dance alike, 24 span most of a turn
    step = np.sin(2 * np.pi * 10 * pos)
    x = np.c_[pos, np.zeros((R, F - 1))]
    D = np.abs(step[:, None] - step[None, :])
    w, rep = choose_music_metric(x, D, np.arange(R), take, take, np.random.default_rng(0))
    by = rep["by_neighbours"]
    assert set(by) == set(NEIGHBOUR_CHOICES) and rep["neighbours"] in NEIGHBOUR_CHOICES
    assert rep["neighbours"] < NEIGHBOURS and by[rep["neighbours"]] == max(by.values())
    assert by[rep["neighbours"]] > by[NEIGHBOURS] + METRIC_MARGIN
    # a dance that follows the position slowly, music that tells it through noise: many
    # neighbours average the noise out, no fewer than the default is taken
    D = np.abs(pos[:, None] - pos[None, :])
    x = np.c_[pos + 0.3 * rng.standard_normal(R), rng.standard_normal((R, F - 1))]
    w, rep = choose_music_metric(x, D, np.arange(R), take, take, np.random.default_rng(0))
    assert rep["neighbours"] > NEIGHBOURS or \
        all(q <= rep["by_neighbours"][NEIGHBOURS] + METRIC_MARGIN for q in rep["by_neighbours"].values())
    assert all(rep["by_neighbours"][k] < rep["by_neighbours"][NEIGHBOURS] for k in NEIGHBOUR_CHOICES if k < NEIGHBOURS)
    # the pack records the count and synth's rating reads it (older packs: the default)
    assert music_neighbours({"rating": {"music_metric": {"chosen": "fitted", "neighbours": 8}}}) == 8
    assert music_neighbours({"rating": {"music_metric": None}}) == NEIGHBOURS


def test_music_metric_weights_the_features_that_carry_the_dance():
    """Motion distance driven by features 0 and 3 only: the metric puts its weight
    there, and the neighbours it finds are the ones whose dances are alike."""
    rng = np.random.default_rng(4)
    R, F = 300, 8
    x = rng.standard_normal((R, F))
    take = np.arange(R) % 6
    D = 0.2 + 0.5 * (x[:, None, 0] - x[None, :, 0]) ** 2 + 0.2 * (x[:, None, 3] - x[None, :, 3]) ** 2
    w = music_metric(x, D, take, np.random.default_rng(0))
    assert w.shape == (F,) and np.all(w >= 0) and w.mean() == pytest.approx(1.0)
    assert w[0] > w[3] > 3 * np.delete(w, [0, 3]).max()
    other = take[:, None] == take[None, :]
    plain = neighbour_weights(x, x, k=10, exclude=other)
    learned = neighbour_weights(x * np.sqrt(w), x * np.sqrt(w), k=10, exclude=other)
    assert (learned * D).sum(axis=1).mean() < 0.8 * (plain * D).sum(axis=1).mean()
    # no pairs across takes: the plain Euclidean distance
    np.testing.assert_array_equal(music_metric(x[:20], D[:20, :20], np.zeros(20, int), np.random.default_rng(0)),
                                  np.ones(F))


def test_intensity_and_structure_figures():
    a = np.array([0.1, 0.5, 0.9, 0.3, 0.7])
    assert ev.intensity_correlation(a, 2 * a + 1) == pytest.approx(1.0)
    assert ev.intensity_correlation(a, -a) == pytest.approx(-1.0)
    assert ev.intensity_correlation(a, np.ones(5)) == 0.0
    rng = np.random.default_rng(0)
    music = rng.normal(size=(30, 4))
    assert ev.structure_agreement(music, music * 3 + 1) == pytest.approx(1.0)
    assert abs(ev.structure_agreement(music, rng.normal(size=(30, 6)))) < 0.3


def test_run_length_counts_runs_of_one_take():
    lib = types.SimpleNamespace(segment_take=np.array([0, 0, 0, 1, 1]),
                                segment_frames=np.array([[0, 10], [10, 20], [20, 30], [0, 10], [10, 20.0]]))
    assert ev.run_length_beats(np.array([0, 1, 2, 3, 4]), lib) == pytest.approx(2.5)  # runs 0-1-2, 3-4
    assert ev.run_length_beats(np.array([2, 0, 4]), lib) == pytest.approx(1.0)


def test_test_option_takes_several_paths():
    argv = ["eval", "A", "B", "--genre", "waltz", "--test", "C", "D", "E", "--json"]
    assert spread_multi_options(argv) == ["eval", "A", "B", "--genre", "waltz", "--test", "C", "--test", "D",
                                          "--test", "E", "--json"]


def test_eval_refuses_a_take_in_training_and_test(tmp_path, capsys):
    from tests.datapaths import data_dir

    root = data_dir("tang2018")
    code = main(["eval", str(root / "DANCE_C_2"), str(root / "DANCE_C_4"), "--genre", "cha-cha",
                 "--test", str(root / "DANCE_C_6"), str(root / "DANCE_C_4"), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and "DANCE_C_4" in err and "both training and test" in err, err
    assert not (tmp_path / "o").exists()


def test_balance_prefers_low_w_among_smooth_non_replay_paths():
    """Two kinds of node: 'good' ones (low true distance, rated low) joined by costly jumps, and a
    chain of natural successors that is free to play. The balance must not pick the replay."""
    from dancekit.balance import MAX_REPLAY, choose_balance
    from dancekit.plugins import host

    n, w = 12, 8
    truth = np.full((n, w), 0.5)
    truth[:, :4] = 0.2  # nodes 0-3 are what the dancer did
    R = np.where(truth < 0.3, 0.40, 0.55)
    costs = np.full((w, w), 1.0, dtype=np.float32)
    np.fill_diagonal(costs, np.inf)
    succ = np.zeros((w, w), dtype=bool)
    for a in range(4, 7):  # 4 -> 5 -> 6 -> 7 -> 4: a free replay loop of bad nodes
        succ[a, a + 1] = True
    succ[7, 4] = True
    costs[succ] = 0.0
    out = choose_balance(lambda k, mw, bw: R.copy(), [truth], costs, succ, 1.0, host().get("solver", "numpy"),
                         lambdas=(0.01, 10.0), successor_costs=(0.0,), music_weights=(0.0, 0.05))
    rows = {(r["lambda"], r["music_weight"]): r for r in out["table"]}
    assert rows[(10.0, 0.0)]["replay"] == 1.0 and rows[(10.0, 0.0)]["W"] == pytest.approx(0.5)
    assert rows[(0.01, 0.0)]["W"] == pytest.approx(0.2) and rows[(0.01, 0.0)]["replay"] <= MAX_REPLAY
    assert out["lambda"] == 0.01 and out["W"] == pytest.approx(0.2)


def _calm_nodes_balance(rng, n, w):
    """A held-out take of ``n`` music segments over ``w`` nodes whose calm nodes lie nearer
    every captured segment (lower W), rated by that truth plus ``mw`` times the music-loudness
    vs node-intensity mismatch; free-ish transitions, no successors. Returns node ranks,
    music ranks, truth, costs, successors and ``rate(k, mw, bw)`` (no beat term)."""
    node_rank = np.linspace(0.0, 1.0, w)
    music_rank = rng.random(n)
    truth = 0.5 + 0.1 * node_rank[None, :] + 0.05 * rng.random((n, w))
    mismatch = np.abs(music_rank[:, None] - node_rank[None, :])
    costs = np.full((w, w), 0.1, dtype=np.float32)
    np.fill_diagonal(costs, np.inf)

    def rate(k, mw, bw):
        return (truth + mw * mismatch).astype(np.float32)

    return node_rank, music_rank, truth, costs, np.zeros((w, w), dtype=bool), rate


def test_balance_picks_the_music_weight_that_dances_as_energetically_as_the_dancers():
    """Calm 'hub' nodes lie a little nearer every captured segment (lower W) but the dancers
    moved at every intensity: the W-only rule keeps the calm dance, the intensity rule
    takes the lowest-W music weight whose dance is as energetic as the captures."""
    from dancekit.balance import INTENSITY_TOLERANCE, choose_balance
    from dancekit.plugins import host

    node_rank, music_rank, truth, costs, succ, rate = _calm_nodes_balance(np.random.default_rng(2), 40, 20)
    kw = dict(lambdas=(0.01,), successor_costs=(0.0,), music_weights=(0.0, 0.05, 0.2, 1.0))
    solver = host().get("solver", "numpy")
    w_only = choose_balance(rate, [truth], costs, succ, 1.0, solver, **kw)
    faithful = choose_balance(rate, [truth], costs, succ, 1.0, solver, intensity=(node_rank, [0.5]), **kw)
    assert w_only["music_weight"] < faithful["music_weight"]
    rows = {r["music_weight"]: r for r in faithful["table"]}
    assert rows[0.0]["intensity_gap"] > 0.3  # the W-best dance is the calmest
    assert faithful["music_weight"] > 0 and abs(rows[faithful["music_weight"]]["intensity_gap"]) <= INTENSITY_TOLERANCE
    lower = [m for m in rows if abs(rows[m]["intensity_gap"]) <= INTENSITY_TOLERANCE]
    assert faithful["W"] == min(rows[m]["W"] for m in lower)


def test_balance_takes_the_smallest_beat_weight_whose_dances_land_on_the_beats_as_the_dancers_do():
    """Off-beat nodes lie a little nearer every captured segment. The beat weight is chosen
    last, at the chosen point, from the smallest up: the smallest weight whose held-out dances' BAS exceeds the
    held-out captures' by BEAT_MARGIN; a capture no better aligned than the W-best dance gets weight 0, one
    better aligned than any weight can make the dance the best-aligned weight. A weight whose
    held-out W is more than BEAT_TOLERANCE above the W at the grid's own weight is not chosen,
    however well its dances land."""
    from dancekit.balance import BEAT_MARGIN, BEAT_TOLERANCE, choose_balance
    from dancekit.plugins import host

    rng = np.random.default_rng(5)
    n, w = 50, 24
    alignment = np.linspace(0.0, 1.0, w)  # node u's boundary alignment
    truth = 0.5 + 0.1 * alignment[None, :] + 0.05 * rng.random((n, w))  # off-beat nodes are nearer
    costs = np.full((w, w), 0.1, dtype=np.float32)
    np.fill_diagonal(costs, np.inf)
    succ = np.zeros((w, w), dtype=bool)
    seen = []

    def rate(k, mw, bw):
        return (truth + bw * (1.0 - alignment)[None, :]).astype(np.float32)

    def dance_bas(k, path):  # stands in for the assembled dance's BAS
        seen.append(k)
        return float(alignment[np.asarray(path)].mean())

    grid = (0.0, 0.02, 0.05, 0.1, 0.3)
    # the grid solved at the largest weight: every smaller one is within the W tolerance
    kw = dict(lambdas=(0.01,), successor_costs=(0.0,), music_weights=(0.0,), beat_weight=0.3, beat_weights=grid)
    solver = host().get("solver", "numpy")
    out = choose_balance(rate, [truth], costs, succ, 1.0, solver, beat=(dance_bas, [0.6]), **kw)
    rows = {r["beat_weight"]: r for r in out["table"]}
    assert set(rows) == set(grid) and set(seen) == {0} and len(seen) == 5
    need = 0.6 * (1 + BEAT_MARGIN)  # the dancers' BAS and a margin
    assert rows[0.0]["bas"] < need <= rows[0.3]["bas"]  # the W-best dance is off the beat
    landing = [b for b in rows if rows[b]["bas"] >= need]
    assert out["beat_weight"] == min(landing) and min(landing) > 0
    assert out["beat_weight"] > 0 and out["bas_needed"] == pytest.approx(need)
    # the margin decides: dancers at 0.45 are reached by weight 0.1 (0.47) but not exceeded by
    # 10 %, so the next weight up is taken
    mid = choose_balance(rate, [truth], costs, succ, 1.0, solver, beat=(dance_bas, [0.45]), **kw)
    assert 0.45 <= rows[0.1]["bas"] < 0.45 * (1 + BEAT_MARGIN) and mid["beat_weight"] == 0.3
    assert mid["bas_dancers"] == pytest.approx(0.45) and mid["bas_needed"] == pytest.approx(0.45 * (1 + BEAT_MARGIN))
    before = len(seen)
    loose = choose_balance(rate, [truth], costs, succ, 1.0, solver, beat=(dance_bas, [0.0]), **kw)
    assert loose["beat_weight"] == 0.0 and loose["W"] == min(r["W"] for r in loose["table"])
    # from the smallest weight up: the first that lands ends the search (one dance judged)
    assert len(seen) == before + 1 and sorted(r["beat_weight"] for r in loose["table"]) == [0.0, 0.3]
    strict = choose_balance(rate, [truth], costs, succ, 1.0, solver, beat=(dance_bas, [1.5]), **kw)
    assert strict["beat_weight"] == 0.3
    plain = choose_balance(rate, [truth], costs, succ, 1.0, solver, **kw)  # no beat: the grid's own weight
    assert plain["beat_weight"] == 0.3 and {r["beat_weight"] for r in plain["table"]} == {0.3}
    # the grid at 0.05: the weights that land (0.1, 0.3) dance further from the captures than
    # the tolerance allows, so the best-aligned weight within it is kept
    near = choose_balance(rate, [truth], costs, succ, 1.0, solver, beat=(dance_bas, [0.6]),
                          **dict(kw, beat_weight=0.05))
    rows = {r["beat_weight"]: r for r in near["table"]}
    assert all(rows[b]["W"] > rows[0.05]["W"] * (1 + BEAT_TOLERANCE) for b in (0.1, 0.3))
    judged = [b for b in rows if "bas" in rows[b]]
    assert sorted(judged) == [0.0, 0.02, 0.05] and near["beat_weight"] == max(judged, key=lambda b: rows[b]["bas"])
    assert near["bas"] < 0.6


def test_follow_rule_takes_the_lowest_w_music_weight_that_follows_the_music_as_the_dancers_do():
    """The dancers' intensity follows the music's loudness (correlation ~0.6); calm nodes lie
    nearer every captured segment. The W-only rule keeps a dance that ignores the music; the
    follow rule takes the lowest-W music weight whose dance follows it at least as closely."""
    from dancekit.balance import FOLLOW_LAMBDA_STEPS, FOLLOW_MARGIN, MIN_FOLLOW, choose_balance, intensity_correlation
    from dancekit.plugins import host

    rng = np.random.default_rng(4)
    node_rank, music_rank, truth, costs, succ, rate = _calm_nodes_balance(rng, 60, 24)
    dancer = np.clip(music_rank + 0.3 * rng.normal(size=len(music_rank)), 0, 1)
    own = intensity_correlation(music_rank, dancer)
    kw = dict(lambdas=(0.01,), successor_costs=(0.0,), music_weights=(0.0, 0.02, 0.05, 0.2, 1.0))
    solver = host().get("solver", "numpy")
    w_only = choose_balance(rate, [truth], costs, succ, 1.0, solver, **kw)
    out = choose_balance(rate, [truth], costs, succ, 1.0, solver, follow=(node_rank, [music_rank], [own]), **kw)
    rows = {r["music_weight"]: r for r in out["table"]}
    assert 0.3 < own and rows[0.0]["intensity_corr"] < own  # the W-best dance does not follow the music
    need = own * (1 + FOLLOW_MARGIN)  # the dancers' own, with the margin
    assert out["music_weight"] > w_only["music_weight"] and out["intensity_corr_needed"] == pytest.approx(need)
    assert out["intensity_corr_dancers"] == pytest.approx(own)
    following = [m for m in rows if rows[m]["intensity_corr"] >= need]
    assert out["music_weight"] in following and out["W"] == min(rows[m]["W"] for m in following)
    # with more lambdas, the weights are tried at the chosen lambda and the next larger ones
    # too, and the pick is the lowest W over all of them that is smooth, no replay and follows
    lams = (0.001, 0.01, 0.1, 1.0, 10.0)
    wide = choose_balance(rate, [truth], costs, succ, 1.0, solver, follow=(node_rank, [music_rank], [own]),
                          **dict(kw, lambdas=lams))
    base_lam = min((r for r in wide["table"] if r["music_weight"] == 0.0 and r["transition"] <= 1.0
                    and r["replay"] <= 0.6), key=lambda r: r["W"])["lambda"]
    up = [lam for lam in lams if lam >= base_lam][:FOLLOW_LAMBDA_STEPS]
    weighted = {(r["lambda"], r["music_weight"]) for r in wide["table"] if r["music_weight"] > 0}
    assert {(lam, mw) for lam in up for mw in (0.02, 0.05)} <= weighted
    assert not any(lam not in up for lam, _ in weighted)
    fits = [r for r in wide["table"] if r["lambda"] in up and r["intensity_corr"] >= need
            and r["transition"] <= 1.0 and r["replay"] <= 0.6]
    assert wide["W"] == min(r["W"] for r in fits)
    # larger lambdas only for the music weights: the first choice (no music weight) is made
    # on ``lambdas`` alone, the follow step may go on into ``follow_lambdas``
    ext = choose_balance(rate, [truth], costs, succ, 1.0, solver, follow=(node_rank, [music_rank], [own]),
                         **dict(kw, lambdas=(0.001, 0.01)), follow_lambdas=(0.01, 100.0))
    assert {r["lambda"] for r in ext["table"]} == {0.001, 0.01, 100.0}
    n_base = 2  # one successor cost, two lambdas: the first rows are the first choice's
    assert {r["lambda"] for r in ext["table"][:n_base]} == {0.001, 0.01}
    assert all(r["music_weight"] == 0.0 for r in ext["table"][:n_base])
    plain = choose_balance(rate, [truth], costs, succ, 1.0, solver, follow=(node_rank, [music_rank], [own]),
                           **dict(kw, lambdas=(0.001, 0.01)))
    assert {r["lambda"] for r in plain["table"]} == {0.001, 0.01}
    # a dancer who does not follow the music asks only for the floor MIN_FOLLOW (0.1)
    free = choose_balance(rate, [truth], costs, succ, 1.0, solver, follow=(node_rank, [music_rank], [-0.5]), **kw)
    assert free["intensity_corr_needed"] == MIN_FOLLOW
    assert free["W"] == min(r["W"] for r in free["table"] if r["intensity_corr"] >= MIN_FOLLOW)


def test_build_pack_refuses_an_unknown_balance_rule(tmp_path):
    from dancekit.build import build_pack
    from dancekit.errors import ArgumentError

    with pytest.raises(ArgumentError, match="--balance"):
        build_pack(["nowhere"], "waltz", tmp_path / "p", balance_rule="fastest")
    assert not (tmp_path / "p").exists()


def test_balance_solves_every_grid_point_under_the_use_limit():
    """With a use limit the balance's held-out dances cannot loop the hub that the plain
    optimum loops, so their W (the hub is nearest every captured segment) is higher at
    every grid point; without it the table is the plain one."""
    from dancekit.balance import choose_balance
    from dancekit.plugins import host

    rng = np.random.default_rng(4)
    n, w = 30, 12
    truth = 0.5 + 0.1 * rng.random((n, w))
    truth[:, 0] = 0.2  # the hub
    R = (truth + 0.05 * rng.random((n, w))).astype(np.float32)
    costs = np.full((w, w), 0.05, dtype=np.float32)
    np.fill_diagonal(costs, 0.0)  # staying on the hub is free
    succ = np.zeros((w, w), dtype=bool)
    kw = dict(lambdas=(0.01, 0.1), successor_costs=(0.0,), music_weights=(0.0,))
    solver = host().get("solver", "cpu")
    plain = choose_balance(lambda k, mw, bw: R.copy(), [truth], costs, succ, 1.0, solver, **kw)
    varied = choose_balance(lambda k, mw, bw: R.copy(), [truth], costs, succ, 1.0, solver, max_uses=2, **kw)
    assert all(r["W"] == pytest.approx(0.2) for r in plain["table"])
    assert all(r["W"] > 0.3 for r in varied["table"])


def _confounded_rows(n_groups=40, rows=24, seed=0):
    """Rows whose groups (music segments) differ in a way that reverses a descriptor's effect:
    within a group, a larger descriptor means a larger label (slope +0.5), while the groups
    with a larger mean descriptor have far smaller labels (slope -2 between groups)."""
    rng = np.random.default_rng(seed)
    g = np.repeat(np.arange(n_groups), rows)
    centre = rng.normal(0, 1, n_groups)
    x = centre[g] + rng.normal(0, 0.3, len(g))
    y = 0.5 * (x - centre[g]) - 2.0 * centre[g] + rng.normal(0, 0.05, len(g))
    other = rng.normal(0, 1, len(g))  # a descriptor that carries nothing
    return np.column_stack([x, other]), y, g


def test_within_groups_fits_how_candidates_of_one_music_segment_differ():
    from sklearn.linear_model import Ridge

    from dancekit.rating import within_groups

    X, y, g = _confounded_rows()
    pointwise = Ridge(alpha=1.0).fit(X, y).coef_[0]
    Xw, yw = within_groups(X, y, g)
    within = Ridge(alpha=1.0).fit(Xw, yw)
    assert pointwise < 0  # the pairs' labels across music segments give the wrong sign
    assert within.coef_[0] == pytest.approx(0.5, abs=0.03)
    # every group's mean is the overall mean; the rows inside a group keep their differences
    for k in (0, 7):
        np.testing.assert_allclose(Xw[g == k].mean(axis=0), X.mean(axis=0), atol=1e-12)
        assert yw[g == k].mean() == pytest.approx(y.mean(), abs=1e-12)
        np.testing.assert_allclose(np.diff(yw[g == k]), np.diff(y[g == k]), atol=1e-12)
    # labels only (a learner that is not linear sees its descriptors as they are)
    Xl, yl = within_groups(X, y, g, features=False)
    np.testing.assert_array_equal(Xl, X)
    np.testing.assert_allclose(yl, yw)
    with pytest.raises(ArgumentError, match="groups"):
        within_groups(X, y, g[:-1])


def test_objective_rows_rank_and_label():
    from dancekit.build import objective_rows
    from dancekit_plugins.learners import BoostedLearner, RidgeLearner

    X, y, g = _confounded_rows(n_groups=6, rows=5)
    tr = {"X": X, "y": y, "row_reference": g}
    Xo, yo = objective_rows(tr, RidgeLearner, "label")
    assert Xo is X and yo is y
    keep = g < 4
    Xr, yr = objective_rows(tr, RidgeLearner, "rank", keep)
    assert len(yr) == keep.sum()
    np.testing.assert_allclose(Xr[g[keep] == 1].mean(axis=0), X[keep].mean(axis=0), atol=1e-12)
    Xb, yb = objective_rows(tr, BoostedLearner, "rank", keep)  # not linear: labels only
    np.testing.assert_array_equal(Xb, X[keep])
    np.testing.assert_allclose(yb, yr)


def test_build_and_eval_refuse_an_unknown_objective_or_one_the_rating_cannot_use(tmp_path, capsys):
    take = data_dir("tang2018") / "DANCE_W_10"
    for cmd in (["build-pack", str(take), "--genre", "waltz", "--out", str(tmp_path / "p")],
                ["eval", str(take), "--genre", "waltz"]):
        for extra, says in ((["--objective", "pairs"], "--objective must be one of label, rank"),
                            (["--objective", "rank", "--rating", "paper"], "is for the descriptor rating")):
            assert main(cmd + extra) == 2
            assert says in capsys.readouterr().err
    assert not (tmp_path / "p").exists()
