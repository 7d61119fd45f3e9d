"""The one home of dancekit's defaults: every command, flow and function takes these.

A plugin or a caller overrides them by argument (``--solver``, ``--lambda``,
``--division-gap``, ``--learner``); nothing else in the package writes them out.
"""
from __future__ import annotations

#: Weight of the transition costs against the rating in eq. 3 (a pack's
#: cross-validated value, :mod:`dancekit.balance`, takes its place where it has one).
DEFAULT_LAMBDA = 0.6
#: Division-segment threshold ``g`` of the paper's DP (rating gap that cuts the song into parts).
DEFAULT_GAP = 0.86
#: Most times one library segment is danced in a song (``--max-uses``; scaled up where a
#: small library dances a long song, :func:`dancekit.solve.use_limit`; 0: no limit, the
#: paper's plain DP). Chosen on tang2018, see :func:`dancekit.solve.solve_varied`.
DEFAULT_MAX_USES = 4
#: How build-pack's balance chooses the descriptor rating's music weight (``--balance``,
#: :mod:`dancekit.balance`): the lowest held-out W whose dance follows the music's
#: loudness at least as closely as the held-out dancers do. Chosen on tang2018
#: leave-one-song-out: waltz intensity correlation 0.009 (rule w) -> 0.211 at G 0.264 -> 0.258.
DEFAULT_BALANCE = "follow"
#: What the descriptor rating's learner fits (``build-pack --objective``,
#: :data:`dancekit.rating.OBJECTIVES`): ``label``, the eq.-1 label of every training pair.
#: ``rank`` was measured against it on tang2018 leave-one-song-out (the rating module).
DEFAULT_OBJECTIVE = "label"
#: Weight of the descriptor rating's beat term, label units, at which the balance's grid is
#: solved and which ``build-pack --beat-weight`` falls back to where ``auto`` has nothing to
#: choose on (a number there fixes another). Measured in
#: :data:`dancekit.descriptors.BEAT_WEIGHT`'s comment.
DEFAULT_BEAT_WEIGHT = 0.05
#: How the beat term's weight is set unless ``--beat-weight`` says: ``auto``, chosen by the
#: balance (:func:`dancekit.balance.choose_balance`'s ``beat``; :data:`DEFAULT_BEAT_WEIGHT` where it
#: has no held-out takes to choose on). Leave one song out on tang2018, seeds 0-2, the fixed
#: 0.05 -> auto, means: cha-cha G 0.137 -> 0.164 (seeds 0-5: 0.140 -> 0.167), waltz 0.245 ->
#: 0.243 (seeds 0-4: 0.245 -> 0.245), rumba 0.206 -> 0.204; cha-cha's seams rougher (share over
#: the captures' 99th-percentile acceleration 0.09 -> 0.14).
DEFAULT_BEAT_RULE = "auto"
#: The solver plugin used unless one is named (threaded CPU kernels; identical results to opencl).
DEFAULT_SOLVER = "cpu"
#: The rating's learner per rating kind (``build-pack --rating``). The descriptor rating's is a
#: ridge regression with no negative weight (``ridge_nonneg``; why, and its figures:
#: :class:`dancekit_plugins.learners.NonNegativeRidgeLearner` and the README); ``ridge`` is the free fit.
DEFAULT_LEARNERS = {"descriptors": "ridge_nonneg", "paper": "boosted"}
#: ``dancekit eval``'s learner per rating kind: the paper's is the free ridge (its correlation
#: coefficients have no sign to constrain; fast, and under eq. 2 on tang2018 as accurate as boosted).
EVAL_LEARNERS = {"descriptors": DEFAULT_LEARNERS["descriptors"], "paper": "ridge"}
#: The quick learner that scores candidate coefficient subsets during the paper's mRMR selection.
SELECTION_LEARNER = "ridge"
