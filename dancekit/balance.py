"""Balance of the synthesis objective, chosen by cross-validation at build time.

Eq. 3 weighs the rating against the transition costs with ``lambda``; the
motion graph makes a take's natural successor free, which, with a flat
rating, makes the optimum replay captured takes. Both, and the weight of the
music-intensity term of the descriptor rating (:mod:`dancekit.descriptors`),
are chosen here on held-out takes of the training data, with the same exact
solver that ``synth`` uses:

for each held-out take, the rating is computed as if the take were new (its
own segments are excluded from the candidates and from the motion prior),
the DP is solved for every grid point, and the held-out synthesis error
``W`` (mean ``Dist_m`` between the captured and the chosen segments; the
distances come from the build's prior matrix, so nothing is recomputed) is
averaged over the held-out takes.

Choice: among the grid points whose paths are smooth (mean transition cost
along the path at most :data:`MAX_TRANSITION` good jumps) and
not replays (share of natural-successor transitions at most
:data:`MAX_REPLAY`), the lowest ``W`` with no music weight; then, at that
``lambda`` and successor cost, the music weight:

- rule ``w``: the largest music weight whose ``W`` is within
  :data:`MUSIC_TOLERANCE` of the best;
- rule ``energy`` (``intensity`` given): the lowest-``W`` music weight whose
  dance is as energetic as the held-out dancers, i.e. whose chosen segments'
  mean motion-intensity rank is within :data:`INTENSITY_TOLERANCE` (or the
  spread of the held-out dancers' own mean ranks, if more) of theirs (else
  the one nearest to it). ``W`` alone rewards "hub" segments, calm ones that
  lie near every dance: on tang2018 cha-cha (leave one song out) rule ``w``
  dances 15 distinct segments to a 158-beat song with a foot planted in 81 %
  of frames (captures 48 %); rule ``energy`` 35 segments and 43 %, but G
  0.14 against 0.22 and foot skating 15.6 % against 10.4 % (captures 10.1 %);
  on waltz (25 songs) it costs G 0.012 and changes the contact share by
  nothing, hence not the default;
- rule ``follow`` (the default, :data:`dancekit.defaults.DEFAULT_BALANCE`;
  ``follow`` given): the lowest-``W`` music weight whose
  dance follows the music as closely as the held-out dancers do: the Pearson
  correlation, over a held-out take's music segments, of the music's loudness
  rank and the chosen segments' motion-intensity rank exceeds the dancers'
  own (mean over the held-out takes) by :data:`FOLLOW_MARGIN`, and at least :data:`MIN_FOLLOW`; else
  the weight whose dance follows it most. The weights are tried at the chosen
  ``lambda`` and the next larger ones (:data:`FOLLOW_LAMBDA_STEPS`), since the
  music term costs smoothness.

Last (``build-pack --beat-weight auto``, the default), at the chosen ``lambda``, successor cost and
music weight, the weight of the rating's beat term (the grid's own is
:data:`dancekit.descriptors.BEAT_WEIGHT`) is chosen from :data:`BEAT_WEIGHT_GRID` (``beat``
given): the smallest weight whose dance lands on the music's beats as the held-out dancers
do, i.e. whose assembled dances' mean beat alignment (BAS,
:func:`dancekit.alignment.dance_beat_alignment`) exceeds the held-out captures' own mean BAS
by :data:`BEAT_MARGIN` (else the weight whose dances are best aligned), among the weights
whose held-out ``W`` is within :data:`BEAT_TOLERANCE` of the ``W`` at the grid's own weight.
The smallest, not the lowest held-out ``W``: between these weights the held-out ``W``
differs by less than its noise (cha-cha, three takes: the lowest-``W`` weight was 0.02-0.05
and G 0.144 at seed 0, against 0.156 for the smallest). The tolerance, because the smallest alone cost waltz: on the
whole waltz pack the held-out ``W`` is 0.6166 at 0.05 and 0.6407 at 0 (3.9 % further), on
cha-cha 0.3296 and 0.3347 (1.5 %). Leave one song out on tang2018 (this machine: AMD Zen 5),
seeds 0-2, fixed 0.05 -> auto without the tolerance -> auto: cha-cha G 0.129 / 0.121 / 0.160
-> 0.155 / 0.151 / 0.183 -> 0.154 / 0.151 / 0.186; waltz 0.257 / 0.231 / 0.247 -> 0.239 /
0.228 / 0.242 (another machine) -> 0.251 / 0.242 / 0.236; rumba 0.195 / 0.209 / 0.213 ->
0.194 / 0.202 / 0.215 (with the tolerance). Cha-cha's seams are rougher with it (share
over the captures' 99th-percentile acceleration 0.09 -> 0.14; the median seam's
acceleration 0.52 -> 0.53 of that percentile). Tried and not kept: a weight
whose held-out seams must also be no rougher than at 0.05 (cha-cha G 0.156 / 0.147 / 0.160,
seams 0.13 / 0.12 / 0.08 against 0.09 / 0.09 / 0.09), one chosen from the chosen segments'
mean boundary alignment against the held-out takes' own (no assembly; its need is not what
BAS sees once the seams are blended: cha-cha G 0.144 at seed 0), with the free ridge a margin
of 1.2 x the dancers' (waltz seed 0 G 0.257 -> 0.246), and a cap (BAS <= 1.5 x the dancers';
README). The margin kept (:data:`BEAT_MARGIN`) came with the non-negative learner, whose
dances rumba's auto weight (mostly 0) left just under the captures' BAS on test songs.

A music or beat weight whose dance is not smooth or is a replay is not chosen.
The music weights are tried at that ``lambda`` and successor cost only (rule
``follow``: also at the next larger lambdas).

Every grid point is solved as synth solves it, with synth's limit on the uses
of one segment (``max_uses``, :func:`dancekit.solve.solve_varied`), so the
balance is chosen for the dance that synth will make.
"""
from __future__ import annotations

import numpy as np

from .defaults import DEFAULT_BEAT_WEIGHT
from .errors import ArgumentError

LAMBDA_GRID = (0.001, 0.003, 0.01, 0.03, 0.1, 0.3)
#: Rule ``follow`` also tries the music weights at these larger lambdas (within
#: :data:`FOLLOW_LAMBDA_STEPS` of the chosen one), but the first choice, with no music weight,
#: is made on :data:`LAMBDA_GRID` alone. With 1.0 in both, on four tang2018 waltz takes (one held
#: out) that first choice took 1.0 on its lowest held-out ``W``, where no music weight steers the
#: dance (G 0.284 -> 0.045); on the starter songs every fold's music weight takes it (leave one
#: song out: G 0.779 -> 0.783, intensity link 0.421 -> 0.448, BAS 0.557 -> 0.575).
FOLLOW_LAMBDA_GRID = LAMBDA_GRID + (1.0,)
#: Successor costs, in units of a good jump (the 1 % quantile of the costs of
#: transitions that are not natural successors, :data:`dancekit.graph.JUMP_QUANTILE`).
SUCCESSOR_COST_GRID = (0.0, 0.1, 0.25, 0.5, 1.0)
MUSIC_WEIGHT_GRID = (0.0, 0.01, 0.02, 0.05, 0.1)
#: Weights of the rating's beat term tried last (``beat`` given to :func:`choose_balance`),
#: in label units; the grid itself is solved at :data:`dancekit.descriptors.BEAT_WEIGHT`.
BEAT_WEIGHT_GRID = (0.0, 0.01, 0.02, 0.03, 0.05, 0.1, 0.2)
#: A beat weight is chosen only if its held-out W is within this share of the W at the
#: grid's own beat weight (the dance must not move further from the captures to land on beats).
BEAT_TOLERANCE = 0.02
#: The held-out dances' beat alignment must exceed the held-out dancers' own by this share:
#: the smallest weight that only reaches it on the held-out takes fell short on test songs
#: (tang2018 rumba, leave one song out, MIN_FOLLOW 0.1, margin 0 -> 0.1: BAS 0.115 / 0.128
#: -> 0.124 / 0.151 at seeds 0-1, captures 0.121; G 0.224 / 0.212 -> 0.225 / 0.216, seed 2
#: unchanged; waltz G 0.282 / 0.275 / 0.255 -> 0.283 / 0.269 / 0.263; cha-cha, already above
#: it, unchanged).
BEAT_MARGIN = 0.1
#: The rule ``energy`` also tries these larger music weights. (Rule ``w`` with them
#: took weights up to 0.5 within its W tolerance: waltz G 0.233 -> 0.218.)
ENERGY_MUSIC_WEIGHTS = (0.2, 0.3, 0.5)
#: The dance's mean motion-intensity rank may lie this far (rank units, [0, 1])
#: from the held-out captures' own, or as far as the held-out dancers' own mean
#: ranks spread (their standard deviation), whichever is more: the dance should
#: be as energetic as the dancers, within how much they differ among themselves
#: (tang2018: 0.043 between the 25 waltz takes, 0.075 between 3 cha-cha takes).
INTENSITY_TOLERANCE = 0.05
#: The largest music weight whose held-out W is within this share of the best W is used.
MUSIC_TOLERANCE = 0.02
#: A dance whose transitions mostly play captured takes on is a replay, not a
#: choreography: grid points whose share of natural-successor transitions is
#: above this are not chosen (unless no point meets it).
MAX_REPLAY = 0.6
#: Smooth enough: the mean transition cost along the path at most this many good jumps.
MAX_TRANSITION = 1.0
HELDOUT_TAKES = 12
#: How the music weight is chosen: ``follow`` (the default), ``w`` (the largest within
#: :data:`MUSIC_TOLERANCE` of the lowest W) or ``energy`` (as energetic as the
#: held-out dancers).
BALANCE_RULES = ("w", "energy", "follow")
#: Rule ``follow``: the dance's per-segment correlation of music loudness and motion
#: intensity must reach the held-out dancers' own, and at least this. With 0, a genre
#: whose dancers do not follow the loudness (tang2018 cha-cha: -0.04) asked for nothing,
#: music weight 0 met it on the held-out takes, and on test songs the dance went against
#: the music at two seeds of three (-0.05, -0.06); 0.1 is about two standard errors of a
#: mean correlation over three held-out takes of ~150 segments.
MIN_FOLLOW = 0.1
#: Rule ``follow``: the dance's correlation must exceed the held-out dancers' own by this share
#: (:data:`BEAT_MARGIN`'s reason: what only reaches the dancers on the held-out takes falls short on
#: test songs). Starter songs, leave one song out, lambda 1.0 in the whole grid: without it the held-out dances
#: reached 0.61-0.72 against their dancers' 0.62-0.65, and the test songs 0.435 against the
#: captures' 0.457 (BAS 0.562 against 0.571, G 0.784); with it 0.455 (BAS 0.573, G 0.789). Where
#: the dancers follow the music less than :data:`MIN_FOLLOW` (every tang2018 fold) the floor
#: decides and the margin changes nothing.
FOLLOW_MARGIN = 0.1
#: Rule ``follow`` tries the music weights at the chosen lambda and at this many grid
#: lambdas in all, from it upward: the music term raises the transition cost (waltz,
#: tang2018: a music weight of 0.02 at lambda 0.01 went over the smoothness limit).
FOLLOW_LAMBDA_STEPS = 3
#: The use limit's price rounds at each grid point, with no repair of what they leave
#: over the limit (:func:`dancekit.solve.solve_varied`; synth repairs it). With synth's
#: 8 rounds and the repair here too, the balance chose larger lambdas, and leave-one-song-out
#: on tang2018 went: cha-cha G 0.142 -> 0.122, its intensity correlation 0.29 -> -0.03;
#: rumba G 0.157 -> 0.225 but intensity 0.21 -> 0.03; waltz G 0.256 -> 0.249.
BALANCE_ROUNDS = 24


def check_beat_weight(value) -> float | str:
    """``--beat-weight``: ``auto`` (chosen by the balance, :func:`choose_balance`'s ``beat``)
    or a fixed weight in [0, 1] (label units). Raises :class:`ArgumentError` otherwise."""
    if isinstance(value, str) and value.strip().lower() == "auto":
        return "auto"
    try:
        w = float(value)
    except (TypeError, ValueError):
        w = float("nan")
    if not 0.0 <= w <= 1.0:  # NaN fails too
        raise ArgumentError(f"--beat-weight must be 'auto' (the default) or a number in [0, 1] (label units; "
                            f"the grid's own is {DEFAULT_BEAT_WEIGHT}), got {value!r}")
    return w


def intensity_correlation(a, b) -> float:
    """Pearson correlation of two ``(n,)`` series (0 where either is constant or n < 3)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if len(a) < 3 or a.std() < 1e-12 or b.std() < 1e-12:
        return 0.0
    return float(np.corrcoef(a, b)[0, 1])


def path_figures(path_nodes: np.ndarray, truth_distances: np.ndarray, costs: np.ndarray,
                 successor: np.ndarray, node_intensity: np.ndarray | None = None) -> dict:
    """W, mean transition cost, take-replay share (and mean intensity rank) of one path.

    Parameters
    ----------
    path_nodes : (n,) int, graph node per music segment
    truth_distances : (n, W) metres, ``Dist_m`` of captured segment j to node u
    costs : (W, W) transition costs (without the successor cost), or a sparse
        graph's :class:`dancekit.graph.EdgeList` (then ``successor`` is not read)
    successor : (W, W) bool, natural successors
    node_intensity : (W,) motion-intensity rank of each node in [0, 1], optional
    """
    p = np.asarray(path_nodes, dtype=np.int64)
    n = len(p)
    w = float(truth_distances[np.arange(n), p].mean())
    out = {"W": w, "transition": 0.0, "replay": 0.0}
    if node_intensity is not None:
        out["intensity"] = float(np.asarray(node_intensity, dtype=float)[p].mean())
    if n < 2:
        return out
    a, b = p[:-1], p[1:]
    from .graph import EdgeList

    if isinstance(costs, EdgeList):
        return dict(out, transition=float(costs.cost(a, b).mean()), replay=float(costs.is_successor(a, b).mean()))
    return dict(out, transition=float(costs[a, b].mean()), replay=float(successor[a, b].mean()))


def choose_balance(rate, truths: list[np.ndarray], costs: np.ndarray, successor: np.ndarray,
                   threshold: float, solver, lambdas=LAMBDA_GRID, successor_costs=SUCCESSOR_COST_GRID,
                   music_weights=MUSIC_WEIGHT_GRID, intensity=None, max_uses: int = 0, follow=None,
                   beat=None, beat_weight: float = 0.0, beat_weights=BEAT_WEIGHT_GRID, follow_lambdas=None) -> dict:
    """Choose ``lambda``, the successor cost, the music weight (and the beat weight) on held-out takes.

    Parameters
    ----------
    rate : callable ``(k, music_weight, beat_weight) -> R (n_k, W)``, the rating of held-out
        take ``k`` (its own nodes already made unreachable)
    truths : list of ``truth_distances (n_k, W)`` metres per held-out take
    costs : (W, W) float32 dense transition costs (diagonal inf), successors at 0;
        or a sparse graph's :class:`dancekit.graph.EdgeList`
    successor : (W, W) bool, natural successors (None with an EdgeList)
    threshold : float, a good jump's cost (> 0; the unit of the successor
        costs and of the smoothness limit)
    solver : a solver object (``dancekit.solve.solve``'s ``solver``)
    intensity : ``(node_rank (W,), capture_rank (K,))``, optional: each node's
        motion-intensity rank and each held-out capture's mean rank (the music
        weight is then chosen for an equally energetic dance, see the module)
    max_uses : every grid point is solved as synth solves, with no segment
        used more than this many times (:func:`dancekit.solve.solve_varied`; 0: no limit),
        but without synth's standing limit (:func:`dancekit.feet.standing_limit`): with
        it here too, tang2018 cha-cha (leave one song out) went from G 0.142 and take
        replay 0.160 to G 0.139 and replay 0.346; and by the price rounds alone
        (:data:`BALANCE_ROUNDS`, no :func:`dancekit.solve.repair_uses`)
    follow : ``(node_rank (W,), music_ranks [(n_k,)], capture_corrs (K,))``, optional (rule
        ``follow``): each node's motion-intensity rank, each held-out take's music-loudness
        rank per music segment, and each held-out dancer's own correlation of the two
    beat : ``(dance_bas, capture_bas (K,))``, optional: ``dance_bas(k, path) -> float``, the BAS
        of held-out take ``k``'s music danced by graph nodes ``path (n_k,)``, and each
        held-out capture's own BAS; the beat weight is then chosen among ``beat_weights``
        (see the module), else it stays ``beat_weight``
    beat_weight : float, the beat weight the grid is solved at (label units)
    follow_lambdas : larger lambdas rule ``follow`` may also try the music weights at (beside
        ``lambdas``; :data:`FOLLOW_LAMBDA_GRID` in a build)

    Returns
    -------
    dict: ``lambda``, ``successor_cost`` (absolute), ``successor_cost_rel``,
    ``music_weight``, ``beat_weight``, ``table`` (a row per grid point: its weights, mean W,
    transition, replay and, with ``intensity``, ``intensity_gap`` (captures' mean rank
    minus the dance's; > 0 is calmer) over the held-out takes; with ``beat``, the rows of
    the beat step also hold ``bas``, the held-out dances' mean BAS); with ``beat``, also
    ``bas`` (the chosen row's), ``bas_dancers`` (the held-out captures' mean BAS) and
    ``bas_needed`` (``bas_dancers * (1 + BEAT_MARGIN)``); with ``follow``, ``intensity_corr`` (the
    chosen row's), ``intensity_corr_dancers`` (the held-out dancers' mean) and
    ``intensity_corr_needed`` (``max(intensity_corr_dancers * (1 + FOLLOW_MARGIN), MIN_FOLLOW)``).
    """
    from .solve import Transitions, solve_varied

    if not truths:
        raise ArgumentError("balance needs at least one held-out take")
    scale = float(threshold) if threshold > 0 else 1.0
    node_rank, capture_rank = (None, None) if intensity is None else intensity
    ratings: dict = {}
    graphs: dict = {}
    paths_at: dict = {}  # each point's held-out paths, for the beat step

    from .graph import EdgeList

    def point(c, lam, mw, bw=beat_weight) -> dict:
        if c not in graphs:
            if isinstance(costs, EdgeList):
                graphs[c] = costs.transitions(c * scale)
            else:
                C = costs.astype(np.float32, copy=True)
                C[successor] += np.float32(c * scale)
                graphs[c] = Transitions.dense(C)
        figs, paths = [], []
        for k, D in enumerate(truths):
            if (k, mw, bw) not in ratings:
                ratings[(k, mw, bw)] = np.ascontiguousarray(rate(k, mw, bw), dtype=np.float32)
            res = solve_varied(ratings[(k, mw, bw)], graphs[c], lam=lam, max_uses=max_uses, pins={}, solver=solver, g=None,
                               rounds=BALANCE_ROUNDS, repair=False)
            figs.append(path_figures(np.asarray(res.path), D, costs, successor, node_rank))
            paths.append(np.asarray(res.path))
        row = {"lambda": lam, "successor_cost_rel": c, "music_weight": mw, "beat_weight": bw,
               **{f: float(np.mean([x[f] for x in figs])) for f in ("W", "transition", "replay")}}
        if beat is not None:
            paths_at[(c, lam, mw, bw)] = paths
        if node_rank is not None:
            row["intensity_gap"] = float(np.mean([cap - x["intensity"] for cap, x in zip(capture_rank, figs)]))
        if follow is not None:
            row["intensity_corr"] = float(np.mean([intensity_correlation(music, follow[0][p])
                                                   for music, p in zip(follow[1], paths)]))
        return row

    mw0 = min(music_weights)
    rows = [point(c, lam, mw0) for c in successor_costs for lam in lambdas]

    def ok(r):
        return r["transition"] <= MAX_TRANSITION * scale and r["replay"] <= MAX_REPLAY

    smooth = [r for r in rows if ok(r)] or [r for r in rows if r["transition"] <= MAX_TRANSITION * scale] or \
        [max(rows, key=lambda r: (r["lambda"], -r["W"]))]
    base = min(smooth, key=lambda r: r["W"])
    larger = node_rank is not None or follow is not None
    weights = sorted(set(music_weights) | (set(ENERGY_MUSIC_WEIGHTS) if larger else set()))
    c0 = base["successor_cost_rel"]
    tried = [point(c0, base["lambda"], mw) for mw in weights if mw != mw0]
    if follow is not None:  # the music term costs smoothness: a larger lambda may win it back
        done = {(r["lambda"], r["music_weight"]) for r in rows + tried if r["successor_cost_rel"] == c0}
        lams = [lam for lam in sorted(set(lambdas) | set(follow_lambdas or ())) if lam > base["lambda"]]
        lams = lams[:FOLLOW_LAMBDA_STEPS - 1]
        tried += [point(c0, lam, mw) for lam in lams for mw in weights if (lam, mw) not in done]
        tried += [r for r in rows if r["successor_cost_rel"] == c0 and r["lambda"] in lams]
    rows += [r for r in tried if r not in rows]
    same = [base] + [r for r in tried if ok(r)]  # a weight that makes the dance a replay is not chosen
    if follow is not None:
        need = max(float(np.mean(follow[2])) * (1.0 + FOLLOW_MARGIN), MIN_FOLLOW)
        following = [r for r in same if r["intensity_corr"] >= need]
        pick = min(following, key=lambda r: r["W"]) if following else max(same, key=lambda r: r["intensity_corr"])
    elif node_rank is not None:
        tolerance = max(INTENSITY_TOLERANCE, float(np.std(capture_rank)))
        faithful = [r for r in same if abs(r["intensity_gap"]) <= tolerance]
        pick = min(faithful, key=lambda r: r["W"]) if faithful else \
            min(same, key=lambda r: (abs(r["intensity_gap"]), r["W"]))
    else:
        within = [r for r in same if r["W"] <= base["W"] * (1 + MUSIC_TOLERANCE)]
        pick = max(within, key=lambda r: r["music_weight"])  # base is among them
    if beat is not None:  # the beat weight last, at the chosen point, from the smallest up
        c, lam, mw = pick["successor_cost_rel"], pick["lambda"], pick["music_weight"]
        dancers_bas = float(np.mean(beat[1]))
        need_beat = dancers_bas * (1.0 + BEAT_MARGIN)
        fit = []
        for bw in sorted(set(beat_weights) | {beat_weight}):
            r = pick if bw == beat_weight else point(c, lam, mw, bw)
            if r is not pick:
                rows.append(r)
            if not (ok(r) or r is pick) or r["W"] > pick["W"] * (1 + BEAT_TOLERANCE):
                continue
            r["bas"] = float(np.mean([beat[0](k, p) for k, p in enumerate(paths_at[(c, lam, mw, bw)])]))
            fit.append(r)
            if r["bas"] >= need_beat:
                break
        pick = fit[-1] if fit[-1]["bas"] >= need_beat else max(fit, key=lambda r: r["bas"])
    return {"lambda": float(pick["lambda"]), "successor_cost_rel": float(pick["successor_cost_rel"]),
            "beat_weight": float(pick["beat_weight"]),
            **({"bas": pick["bas"], "bas_dancers": dancers_bas, "bas_needed": need_beat} if beat is not None else {}),
            **({"intensity_corr": pick["intensity_corr"], "intensity_corr_needed": need,
                "intensity_corr_dancers": float(np.mean(follow[2]))} if follow is not None else {}),
            "successor_cost": float(pick["successor_cost_rel"] * scale), "music_weight": float(pick["music_weight"]),
            "W": pick["W"], "table": rows}
