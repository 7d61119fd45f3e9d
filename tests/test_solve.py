"""The choreography DP (dancekit.solve) and its numpy, cpu and opencl solvers."""
from __future__ import annotations

import numpy as np
import pytest

from tests.datapaths import skip_or_fail

from dancekit.errors import ArgumentError, DancekitError, SynthesisError
from dancekit.plugins import host
from dancekit.solve import (Transitions, brute_force, divisions, forward_pass_numpy, objective, solve,
                            solve_chain_with)

SOLVERS = ["numpy", "cpu", "opencl"]

NUMPY = host().get("solver", "numpy")
CPU = host().get("solver", "cpu")


def random_problem(rng, n, w, p_forbidden=0.0):
    R = rng.random((n, w), dtype=np.float32)
    T = rng.random((w, w), dtype=np.float32)
    if p_forbidden:
        T[rng.random((w, w)) < p_forbidden] = np.inf
    return R, T


def graph(T, sparse):
    return Transitions.from_dense(T) if sparse else Transitions.dense(T)


def loop_objective(R, T, lam, path):
    total = 0.0
    for j, u in enumerate(path):
        total += float(R[j, u])
        if j:
            total += lam * float(T[path[j - 1], u])
    return total


def constrained_one_way(R, T, lam, pins):
    """One-way Viterbi in float64 where a pinned step keeps only its pinned state."""
    n, w = R.shape
    Rm = R.astype(np.float64).copy()
    for j, u in pins.items():
        keep = Rm[j, u]
        Rm[j] = np.inf
        Rm[j, u] = keep
    L = np.where(np.isinf(T), np.inf, lam * T.astype(np.float64))
    H = Rm[0].copy()
    back = np.zeros((n, w), dtype=np.int64)
    for j in range(1, n):
        M = H[:, None] + L
        back[j] = M.argmin(axis=0)
        H = M.min(axis=0) + Rm[j]
    path = [int(np.argmin(H))]
    for j in range(n - 1, 0, -1):
        path.append(int(back[j, path[-1]]))
    return np.array(path[::-1]), float(H.min())


@pytest.fixture(scope="module", params=SOLVERS)
def solver(request):
    s = host().get("solver", request.param)
    if request.param == "opencl":
        from dancekit_plugins import solver_opencl

        try:
            solver_opencl.device()
        except DancekitError as e:  # a machine without an OpenCL device
            skip_or_fail(str(e))
    return s


# -- against brute force ------------------------------------------------------------
@pytest.mark.parametrize("sparse", [False, True])
def test_solvers_match_brute_force(solver, sparse):
    """Every solver finds the brute-force optimum, with pins and, on every other trial,
    other costs into some phrase starts (one-way, one-way from the end, two-way parts)."""
    rng = np.random.default_rng(7)
    checked = infeasible = phrased = moved = 0
    for trial in range(60):
        n = int(rng.integers(1, 7))
        w = int(rng.integers(2, 5))
        R, T = random_problem(rng, n, w, p_forbidden=0.35)
        lam = float(rng.choice([0.0, 0.6, 1.7]))
        pins = {}
        for _ in range(int(rng.integers(0, 3))):
            pins[int(rng.integers(0, n))] = int(rng.integers(0, w))
        phrase = {}
        if trial % 2 and n > 1:
            A = np.where(np.isfinite(T), T + 3.0 * rng.random((w, w)), np.inf).astype(np.float32)
            phrase = {"phrase_starts": sorted({int(j) for j in rng.integers(1, n, size=int(rng.integers(1, n)))}),
                      "phrase_transitions": graph(A, sparse)}
        bp, bc = brute_force(R, T, lam, pins, **phrase)
        tr = graph(T, sparse)
        if bp is None:
            with pytest.raises((SynthesisError, ArgumentError)):
                solve(R, tr, lam, pins=pins, solver=solver, g=None, **phrase)
            infeasible += 1
            continue
        res = solve(R, tr, lam, pins=pins, solver=solver, g=None, **phrase)
        np.testing.assert_array_equal(res.path, bp, err_msg=f"trial {trial}: n={n} w={w} pins={pins} {phrase}")
        assert res.cost == pytest.approx(bc, rel=1e-6, abs=1e-6)
        checked += 1
        if phrase:
            phrased += 1
            moved += not np.array_equal(bp, brute_force(R, T, lam, pins)[0])
    assert checked >= 20 and infeasible >= 1  # both branches were exercised
    assert phrased >= 10 and moved >= 2  # and the phrase costs changed some optima


def test_chain_cost_matches_brute_force_with_both_ends(solver):
    rng = np.random.default_rng(3)
    for n in (2, 3, 4, 5, 6):
        R, T = random_problem(rng, n, 4, p_forbidden=0.2)
        bp, bc = brute_force(R, T, 0.6, {0: 1, n - 1: 2})
        if bp is None:
            with pytest.raises(SynthesisError):
                solver.solve_chain(R, Transitions.dense(T), 0.6, start=1, end=2)
            continue
        path, cost = solver.solve_chain(R, Transitions.dense(T), 0.6, start=1, end=2)
        np.testing.assert_array_equal(path, bp)
        assert cost == pytest.approx(bc, rel=1e-6)


def test_phrase_starts_are_checked():
    rng = np.random.default_rng(0)
    R, T = random_problem(rng, 5, 3, p_forbidden=0.0)
    s = host().get("solver", "numpy")
    with pytest.raises(ArgumentError, match="1..4"):
        solve(R, T, 1.0, solver=s, phrase_starts=[0, 2], phrase_transitions=T)
    with pytest.raises(ArgumentError, match="same"):
        solve(R, T, 1.0, solver=s, phrase_starts=[2], phrase_transitions=T[:2, :2])

    class OldSolver:
        name = "old"

        def solve_chain(self, scores, transitions, lam, start=None, end=None):
            return s.solve_chain(scores, transitions, lam, start=start, end=end)

    with pytest.raises(ArgumentError, match="phrase"):
        solve(R, T, 1.0, solver=OldSolver(), g=None, phrase_starts=[2], phrase_transitions=T + 1)
    assert solve(R, T, 1.0, solver=OldSolver(), g=None).cost == pytest.approx(solve(R, T, 1.0, solver=s, g=None).cost)


# -- solvers against each other -----------------------------------------------------
@pytest.mark.parametrize("sparse", [False, True])
@pytest.mark.parametrize("ends", [(None, None), (5, None), (None, 9), (5, 9)])
def test_solvers_agree_exactly(sparse, ends):
    rng = np.random.default_rng(11)
    R, T = random_problem(rng, 50, 200, p_forbidden=0.9 if sparse else 0.05)
    tr = graph(T, sparse)
    ref_path, ref_cost = host().get("solver", "numpy").solve_chain(R, tr, 0.6, *ends)
    assert ref_cost == pytest.approx(objective(R, T, 0.6, ref_path), rel=1e-6)
    for name in ("cpu", "opencl"):
        s = host().get("solver", name)
        try:
            path, cost = s.solve_chain(R, tr, 0.6, *ends)
        except DancekitError as e:
            if name == "opencl" and "opencl" in str(e).lower():
                skip_or_fail(f"no OpenCL device for the comparison: {e}")
            raise
        np.testing.assert_array_equal(path, ref_path, err_msg=name)
        assert cost == ref_cost  # same float32 operations in the same order


# -- the cpu solver's pruned dense step ---------------------------------------------
def _cpu_forward(R, T, lam=0.6):
    from dancekit_plugins.solver_cpu import forward_pass_cpu

    W = Transitions.dense(T).weighted(lam)
    stats = np.zeros(4, np.int64)
    H, back = forward_pass_cpu(R[0], W, R[1:], stats)
    return H, back, stats, forward_pass_numpy(R[0], W, R[1:])


def test_pruned_dense_step_equals_full_scan_on_random_costs():
    """Spread-out costs: the seeds bound well, most steps prune, and the result is bit-exact."""
    rng = np.random.default_rng(21)
    R, T = random_problem(rng, 60, 700)
    H, back, stats, (H_ref, back_ref) = _cpu_forward(R, T)
    assert stats[0] >= 50 and stats[1] == 0  # pruned steps, full-scan steps
    nch = -(-700 // 64)
    assert stats[2] < 0.3 * stats[0] * nch * 700  # most (source, block) pairs were skipped
    np.testing.assert_array_equal(H, H_ref)
    np.testing.assert_array_equal(back, back_ref)


@pytest.mark.parametrize("seed", range(6))
def test_pruned_dense_step_keeps_lowest_source_on_ties(seed):
    """Quantised costs and ratings make many exact ties; forbidden edges and unreachable states too."""
    rng = np.random.default_rng(seed)
    n, w = 30, int(rng.integers(65, 400))
    R = rng.integers(0, 4, (n, w)).astype(np.float32) * 0.25
    T = rng.integers(0, 5, (w, w)).astype(np.float32) * 0.5
    T[rng.random((w, w)) < 0.2] = np.inf
    if seed % 2:
        R[:, rng.random(w) < 0.4] = np.inf
    H, back, stats, (H_ref, back_ref) = _cpu_forward(R, T)
    assert stats[0] > 0
    np.testing.assert_array_equal(H, H_ref)
    reach = np.isfinite(H_ref)
    np.testing.assert_array_equal(back[-1][reach], back_ref[-1][reach])
    np.testing.assert_array_equal(back[np.isfinite(R[1:])], back_ref[np.isfinite(R[1:])])


def test_pruned_dense_step_tie_between_seed_and_lower_source():
    """A seed (low H) and a lower-numbered non-seed source reach a target at exactly the same cost."""
    w = 200
    R = np.zeros((2, w), np.float32)
    R[0, :100] = 1.0  # sources 100.. have the smallest H: they are the seeds
    T = np.full((w, w), 5.0, np.float32)
    T[100:, :] = 1.0  # every seed reaches every target at 0 + 1
    T[np.arange(100), np.arange(100)] = 0.0  # source b < 100 reaches b at 1 + 0: a tie
    H, back, stats, (H_ref, back_ref) = _cpu_forward(R, T, lam=1.0)
    assert stats[0] == 1
    np.testing.assert_array_equal(back[0, :100], np.arange(100))  # the lower source wins the tie
    np.testing.assert_array_equal(back[0, 100:], 100)
    np.testing.assert_array_equal(back, back_ref)
    np.testing.assert_array_equal(H, H_ref)


def test_flat_costs_switch_to_full_scan_and_back():
    """Costs that bound nothing (constant T) make the kernel scan in full, then try pruning again."""
    from dancekit_plugins.solver_cpu import RESCAN_STEPS

    rng = np.random.default_rng(3)
    w = 300
    R = np.zeros((3 * RESCAN_STEPS, w), np.float32)
    T = np.full((w, w), 0.5, np.float32) + rng.random((w, w), dtype=np.float32) * 1e-4
    H, back, stats, (H_ref, back_ref) = _cpu_forward(R, T)
    assert stats[1] >= RESCAN_STEPS and stats[0] >= 2
    np.testing.assert_array_equal(H, H_ref)
    np.testing.assert_array_equal(back, back_ref)


def test_dense_and_sparse_agree():
    rng = np.random.default_rng(5)
    R, T = random_problem(rng, 40, 120, p_forbidden=0.7)
    a = solve(R, Transitions.dense(T), solver=CPU, g=None, pins={10: 3})
    b = solve(R, Transitions.from_dense(T), solver=CPU, g=None, pins={10: 3})
    np.testing.assert_array_equal(a.path, b.path)
    assert a.cost == b.cost


# -- two-way DP --------------------------------------------------------------------
@pytest.mark.parametrize("seed", range(4))
def test_two_way_matches_constrained_one_way(seed):
    rng = np.random.default_rng(100 + seed)
    n, w = int(rng.integers(8, 40)), int(rng.integers(5, 60))
    R, T = random_problem(rng, n, w, p_forbidden=0.1)
    js = rng.choice(n, size=4, replace=False)
    pins = {int(j): int(rng.integers(0, w)) for j in js}
    want_path, want_cost = constrained_one_way(R, T, 0.6, pins)
    if not np.isfinite(want_cost):
        with pytest.raises(DancekitError):
            solve(R, T, 0.6, pins=pins, solver=NUMPY, g=None)
        return
    res = solve(R, T, 0.6, pins=pins, solver=NUMPY, g=None)
    assert any(kind == "two-way" for _, _, kind in res.parts)
    np.testing.assert_array_equal(res.path, want_path)
    assert res.cost == pytest.approx(want_cost, rel=1e-6)
    # one part with both ends fixed, straight through the chain driver
    j0, j1 = min(pins), max(pins)
    inner = {j - j0: u for j, u in pins.items() if j in (j0, j1)}
    p2, c2 = constrained_one_way(R[j0:j1 + 1], T, 0.6, inner)
    p, c = solve_chain_with(forward_pass_numpy, R[j0:j1 + 1], T, 0.6, start=pins[j0], end=pins[j1])
    if np.isfinite(c2):
        np.testing.assert_array_equal(p, p2)
        assert c == pytest.approx(c2, rel=1e-6)


def test_parts_in_parallel_same_as_serial():
    rng = np.random.default_rng(9)
    R, T = random_problem(rng, 60, 30)
    pins = {7: 1, 20: 4, 33: 2, 50: 0}
    a = solve(R, T, pins=pins, solver=CPU, g=None, jobs=1)
    b = solve(R, T, pins=pins, solver=CPU, g=None, jobs=4)
    np.testing.assert_array_equal(a.path, b.path)
    assert a.cost == b.cost
    assert [p[:2] for p in a.parts] == [(0, 7), (7, 20), (20, 33), (33, 50), (50, 59)]
    assert all(a.path[j] == u for j, u in pins.items())


# -- divisions ----------------------------------------------------------------------
def test_divisions_on_constructed_scores():
    rng = np.random.default_rng(2)
    n, w = 30, 12
    R = 0.3 + 0.1 * rng.random((n, w), dtype=np.float32)
    clear = [4, 17, 25]
    for j in clear:
        R[j] = 0.95
        R[j, j % w] = 0.05  # beats the rest by 0.90 > 0.86
    R[10] = 0.95
    R[10, 3] = 0.15  # beats the rest by 0.80: not a division at g = 0.86
    assert divisions(R, 0.86) == clear
    assert divisions(R, 0.5) == sorted(clear + [10])
    T = rng.random((w, w), dtype=np.float32)
    res = solve(R, T, solver=NUMPY)
    assert res.fixed == {j: j % w for j in clear}
    assert all(res.path[j] == j % w for j in clear)
    assert [p[:2] for p in res.parts] == [(0, 4), (4, 17), (17, 25), (25, 29)]
    assert solve(R, T, solver=NUMPY, g=None).fixed == {}


# -- bad input ---------------------------------------------------------------------
def test_bad_inputs_raise():
    rng = np.random.default_rng(4)
    R, T = random_problem(rng, 6, 5)
    with pytest.raises(ArgumentError, match="lambda"):
        solve(R, T, lam=-0.1, solver=NUMPY)
    Rn = R.copy()
    Rn[2, 3] = np.nan
    with pytest.raises(ArgumentError, match="NaN"):
        solve(Rn, T, solver=NUMPY)
    with pytest.raises(ArgumentError, match="music segment 6"):
        solve(R, T, pins={6: 0}, solver=NUMPY)
    with pytest.raises(ArgumentError, match="music segment -1"):
        solve(R, T, pins={-1: 0}, solver=NUMPY)
    with pytest.raises(ArgumentError, match="motion segment 5"):
        solve(R, T, pins={1: 5}, solver=NUMPY)
    with pytest.raises(ArgumentError, match="transitions have 4"):
        solve(R, T[:4, :4], solver=NUMPY)
    Tf = T.copy()
    Tf[1, 2] = np.inf
    with pytest.raises(ArgumentError, match="contradictory pins"):
        solve(R, Tf, pins={3: 1, 4: 2}, solver=NUMPY)
    # motion segment 0 cannot be entered: a pin on it after the first segment has no path
    Tz = T.copy()
    Tz[:, 0] = np.inf
    with pytest.raises(SynthesisError, match="no feasible"):
        solve(R, Tz, pins={3: 0}, solver=NUMPY, g=None)
    with pytest.raises(SynthesisError, match="no feasible"):
        solve(R, Transitions.from_dense(Tz), pins={0: 2, 3: 0}, solver=CPU, g=None)
    Tnan = T.copy()
    Tnan[0, 0] = np.nan
    with pytest.raises(ArgumentError, match="NaN"):
        Transitions.dense(Tnan)
    with pytest.raises(ArgumentError, match="twice"):
        Transitions.sparse([0, 0], [1, 1], [0.1, 0.2], 3)
    with pytest.raises(ArgumentError, match="solver"):
        solve(R, T, solver=3)


def test_opencl_missing_raises_with_install_hint(monkeypatch):
    from dancekit_plugins import solver_opencl

    import sys

    monkeypatch.setattr(solver_opencl, "cl", None)
    monkeypatch.setattr(solver_opencl, "_device", None)
    monkeypatch.setitem(sys.modules, "pyopencl", None)  # "import pyopencl" raises ImportError
    R, T = random_problem(np.random.default_rng(0), 4, 3)
    with pytest.raises(DancekitError, match=r"pip install 'dancekit\[opencl\]'"):
        solver_opencl.OpenCLSolver().solve_chain(R, Transitions.dense(T), 0.6)


# -- objective and transitions ------------------------------------------------------
def test_objective_is_recomputed_from_scores_and_costs():
    rng = np.random.default_rng(8)
    R, T = random_problem(rng, 25, 15, p_forbidden=0.2)
    res = solve(R, Transitions.from_dense(T), lam=0.8, solver=NUMPY, g=None, pins={12: 3})
    assert res.cost == pytest.approx(loop_objective(R, T, 0.8, res.path), rel=1e-12)
    bad = res.path.copy()
    a, b = np.argwhere(np.isinf(T))[0]
    bad[:2] = a, b
    assert objective(R, T, 0.8, bad) == np.inf
    assert objective(R, T, 0.0, bad) == np.inf  # forbidden stays forbidden at lam = 0


def test_transitions_views():
    rng = np.random.default_rng(6)
    _, T = random_problem(rng, 1, 9, p_forbidden=0.4)
    d, s = Transitions.dense(T), Transitions.from_dense(T)
    assert not d.is_sparse and s.is_sparse
    assert d.n_edges == s.n_edges == int(np.isfinite(T).sum())
    assert d.matrix.flags.c_contiguous and d.reversed().matrix.flags.c_contiguous
    np.testing.assert_array_equal(d.reversed().matrix, T.T)
    np.testing.assert_array_equal(s.reversed().to_dense(), T.T)
    a, b = rng.integers(0, 9, 200), rng.integers(0, 9, 200)
    np.testing.assert_array_equal(s.cost(a, b), T[a, b])
    np.testing.assert_array_equal(d.cost(a, b), T[a, b])
    # in-edges of each target, sources ascending
    for tgt in range(9):
        lo, hi = s.in_indptr[tgt], s.in_indptr[tgt + 1]
        np.testing.assert_array_equal(s.in_sources[lo:hi], np.flatnonzero(np.isfinite(T[:, tgt])))
    L = d.weighted(0.0).matrix
    assert np.isinf(L[np.isinf(T)]).all() and (L[np.isfinite(T)] == 0).all()


def test_solver_plugins_registered():
    for name in SOLVERS:
        assert host().get("solver", name).name == name


@pytest.mark.parametrize("numba_first", [False, True])
def test_dancekit_asks_numba_for_openmp_threads_unless_the_user_chose(numba_first):
    import os
    import subprocess
    import sys

    code = ("import numba\n" if numba_first else "") + (
        "import dancekit, numba\nprint(' '.join(numba.config.THREADING_LAYER_PRIORITY))")
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_THREADING_LAYER")}

    def priority(extra):
        run = subprocess.run([sys.executable, "-c", code], env={**env, **extra}, capture_output=True,
                             text=True, check=True)
        return run.stdout.split("\n")[0]

    assert priority({}) == "omp workqueue tbb"
    assert priority({"NUMBA_THREADING_LAYER_PRIORITY": "tbb omp workqueue"}) == "tbb omp workqueue"


def test_threads_follow_the_load(monkeypatch):
    """The threaded kernels take only the cores other processes leave free."""
    import numba

    from dancekit_plugins import solver_cpu as sc

    pool = numba.get_num_threads()
    monkeypatch.setenv("DANCEKIT_SOLVER_THREADS", "auto")
    monkeypatch.setattr(sc.os, "sched_getaffinity", lambda pid: set(range(pool)))
    monkeypatch.setattr(sc, "runnable_others", lambda: 0)
    assert sc.solver_threads() == pool
    monkeypatch.setattr(sc, "runnable_others", lambda: pool)  # every core busy: one thread
    assert sc.solver_threads() == 1
    monkeypatch.setattr(sc, "runnable_others", lambda: None)  # unknown load: the pool
    assert sc.solver_threads() == pool
    monkeypatch.setenv("DANCEKIT_SOLVER_THREADS", "1")
    assert sc.solver_threads() == 1
    monkeypatch.setenv("DANCEKIT_SOLVER_THREADS", "many")
    with pytest.raises(ArgumentError, match="DANCEKIT_SOLVER_THREADS"):
        sc.solver_threads()
    others = sc.runnable_others()
    assert others is None or others >= 0


def test_a_planned_problem_runs_numpy_past_the_budget_where_what_is_left_fits():
    """Told the work to come (Solver.plan, as solve_varied tells it its rounds), the cpu
    solver runs numpy to the end when all of it takes numpy no longer than loading the
    kernels and running it on them, even past the load budget in sum of seconds (without
    the plan it loads the kernels once numpy has spent the budget); plan(None) brings back
    the rule without a horizon. Results equal numpy's either way."""
    import subprocess
    import sys

    code = r"""
import sys, numpy as np
from dancekit.solve import Transitions, forward_pass_numpy
from dancekit_plugins import solver_cpu as sc
rng = np.random.default_rng(3)
R = rng.random((60, 300), dtype=np.float32)
W = Transitions.dense(rng.random((300, 300), dtype=np.float32)).weighted(0.6)
work = 59 * 300 ** 2
solver = sc.CpuSolver()
sc.NUMPY_FIRST_SECONDS = 1.0
sc._numpy_done["dense"] = [sc.NUMPY_RATE_PRIOR["dense"] * 0.999, 0.999]  # the budget nearly spent, at the
# prior's rate: without a plan, the next solve loads the kernels
solver.plan(4 * work)   # a few ms a solve: all four fit the budget, numpy for all
for _ in range(4):
    H, back = sc.forward_pass_cpu(R[0], W, R[1:])
print("numba" in sys.modules)
solver.plan(None)
H2, back2 = sc.forward_pass_cpu(R[0], W, R[1:])
print("numba" in sys.modules)
Hr, br = forward_pass_numpy(R[0], W, R[1:])
assert np.array_equal(H, Hr) and np.array_equal(back, br) and np.array_equal(H2, Hr) and np.array_equal(back2, br)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["False", "True"]
    # a plan numpy does not fit (kernels as good as free): the rule without a horizon, which
    # with the budget spent loads the kernels; kernels no faster than numpy (a small pack's
    # serial scan): numpy however much is planned
    code = r"""
import sys, numpy as np
from dancekit.solve import Transitions
from dancekit_plugins import solver_cpu as sc
rng = np.random.default_rng(3)
R = rng.random((60, 300), dtype=np.float32)
W = Transitions.dense(rng.random((300, 300), dtype=np.float32)).weighted(0.6)
sc.NUMPY_FIRST_SECONDS = 1.0
sc.RATE_PRIOR_SECONDS = 0.0
sc._numpy_done["dense"] = [59 * 300 ** 2 / 0.004 * 0.999, 0.999]  # 0.999 s spent, 4 ms a solve
sc.KERNEL_RATE_PRIOR["dense"] = @K@
sc.CpuSolver().plan(1000 * 59 * 300 ** 2)  # 4 s on numpy
sc.forward_pass_cpu(R[0], W, R[1:])
print("numba" in sys.modules)
"""
    # ... and across problems: numpy's excess over the kernels adds up to the load cost
    code_many = code.replace('sc.RATE_PRIOR_SECONDS = 0.0', 'sc.RATE_PRIOR_SECONDS = 0.0; sc._numpy_excess = 0.999')
    code_many = code_many.replace('sc.CpuSolver().plan(1000 * 59 * 300 ** 2)  # 4 s on numpy',
                                  'sc.CpuSolver().plan(4 * 59 * 300 ** 2)')
    out = subprocess.run([sys.executable, "-c", code_many.replace("@K@", "1e12")], capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["True"]
    for kernel, loads in (("1e12", "True"), ('sc.numpy_rate("dense")', "False")):
        out = subprocess.run([sys.executable, "-c", code.replace("@K@", kernel)], capture_output=True,
                             text=True, timeout=300)
        assert out.returncode == 0, out.stderr
        assert out.stdout.split() == [loads]


def test_first_small_solve_of_a_process_skips_numba():
    """A fresh process's first small cpu solves run numpy's forward pass (same result) without
    importing numba; one predicted to take numpy past NUMPY_FIRST_SECONDS, counting the seconds
    numpy already spent, loads the kernels."""
    import subprocess
    import sys

    code = r"""
import sys, numpy as np
from dancekit.solve import Transitions, forward_pass_numpy
from dancekit_plugins import solver_cpu as sc
rng = np.random.default_rng(1)
def problem(n, w):
    R = rng.random((n, w), dtype=np.float32); T = rng.random((w, w), dtype=np.float32)
    return R, Transitions.dense(T).weighted(0.6)
sc.NUMPY_FIRST_SECONDS = 0.05
R1, W1 = problem(50, 300)          # 4.4e6 relaxations: ~0.005 s on numpy
H1, back1 = sc.forward_pass_cpu(R1[0], W1, R1[1:])   # the numpy path
print("numba" in sys.modules, sc._kernels is None)
assert 0 < sc.numpy_seconds() < sc.NUMPY_FIRST_SECONDS and sc._numpy_done["dense"][0] > 0
assert "sparse" not in sc._numpy_done  # a dense pass's rate does not stand for a sparse one
R, W = problem(600, 800)           # 3.8e8: predicted past the budget at numpy's measured rate
assert 599 * 800 ** 2 / sc.numpy_rate("dense") > sc.NUMPY_FIRST_SECONDS
H, back = sc.forward_pass_cpu(R[0], W, R[1:])
Hr, br = forward_pass_numpy(R[0], W, R[1:])
assert np.array_equal(H, Hr) and np.array_equal(back, br)
print("numba" in sys.modules, sc._kernels is None)
H2, back2 = sc.forward_pass_cpu(R1[0], W1, R1[1:])   # the first problem again, now on the kernels
assert np.array_equal(H1, H2) and np.array_equal(back1, back2)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["False", "True", "True", "False"]
    # many small solves: numpy until the seconds it spent reach the budget, then the kernels
    code = r"""
import numpy as np
from dancekit.solve import Transitions
from dancekit_plugins import solver_cpu as sc
sc.NUMPY_FIRST_SECONDS = 0.1
rng = np.random.default_rng(2)
R = rng.random((50, 300), dtype=np.float32)
W = Transitions.dense(rng.random((300, 300), dtype=np.float32)).weighted(0.6)
solves = 0
while sc._kernels is None and solves < 10000:
    sc.forward_pass_cpu(R[0], W, R[1:]); solves += 1
print(solves, sc.numpy_seconds())
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    solves, spent = out.stdout.split()
    # each solve is predicted from the last one's rate: on a busy machine the last may run over by a little
    assert 2 < int(solves) < 10000 and 0.02 < float(spent) <= 0.13


def _hub_problem(n=30, w=12, seed=5):
    """Node 0 is rated best for every music segment (a 'hub'); the rest vary."""
    rng = np.random.default_rng(seed)
    R = (0.3 + 0.2 * rng.random((n, w))).astype(np.float32)
    R[:, 0] = 0.1
    T = np.full((w, w), 0.05, dtype=np.float32)
    np.fill_diagonal(T, 0.0)  # staying on the hub is free
    return R, T


def test_use_limit_keeps_a_hub_from_dancing_the_whole_song():
    from dancekit.solve import solve_varied, use_limit

    R, T = _hub_problem()
    n, w = R.shape
    cpu = host().get("solver", "cpu")
    plain = solve(R, T, lam=0.5, solver=cpu, g=None)
    assert (plain.path == 0).all()  # the plain optimum loops the hub
    assert solve_varied(R, T, lam=0.5, max_uses=0, solver=cpu, g=None).path.tolist() == plain.path.tolist()
    limit = use_limit(2, n, w)
    assert limit == int(np.ceil(2 * n / w)) == 5
    varied = solve_varied(R, T, lam=0.5, max_uses=2, solver=cpu, g=None)
    uses = np.bincount(varied.path, minlength=w)
    assert uses.max() <= limit and varied.variety["over"] == 0 and varied.variety["most_uses"] == uses.max()
    assert len(np.unique(varied.path)) >= n / limit
    assert varied.cost == pytest.approx(objective(R, T, 0.5, varied.path))  # eq. 3 of the unpriced rating
    assert varied.cost >= plain.cost - 1e-9
    assert (R[:, 0] == np.float32(0.1)).all()  # the caller's rating is not priced in place


def test_use_limit_counts_only_the_counted_music_segments():
    from dancekit.solve import solve_varied

    R, T = _hub_problem()
    n, w = R.shape
    counted = np.ones(n, dtype=bool)
    counted[:20] = False  # say, an idle intro that may hold the hub
    cpu = host().get("solver", "cpu")
    res = solve_varied(R, T, lam=0.5, max_uses=2, counted=counted, solver=cpu, g=None)
    assert res.variety["use_limit"] == 2  # the limit of the 10 counted segments: max(2, ceil(2 * 10 / 12))
    assert np.bincount(res.path[counted], minlength=w).max() <= 2
    assert (res.path[:20] == 0).sum() > 2  # the uncounted segments keep their best node
    with pytest.raises(ArgumentError, match="max-uses"):
        solve_varied(R, T, max_uses=-1, solver=cpu)
    with pytest.raises(ArgumentError, match="counted"):
        solve_varied(R, T, max_uses=2, counted=np.ones(3, bool), solver=cpu)


def test_row_prices_spread_each_rows_best_segment_to_the_limit():
    """The starting prices of the use limit: under them no segment is the row minimum of more
    than the limit's counted rows (no DP), and no price is negative; uncounted rows are free."""
    from dancekit.solve import _row_prices

    R, _ = _hub_problem()
    rows = np.ones(len(R), dtype=bool)
    rows[:6] = False
    price = _row_prices(R, rows, limit=3, step=0.002)
    assert price.min() >= 0 and price[0] > 0.1  # the hub is priced above its lead of 0.2-0.4
    picks = np.argmin(R[rows] + price[None, :], axis=1)
    assert np.bincount(picks).max() <= 3
    assert (_row_prices(R, rows, limit=len(R), step=0.002) == 0).all()  # nothing over: no price


def test_use_limit_keeps_prices_finite_where_a_music_segment_has_one_allowed_segment():
    """Music segments that may dance only the hub (every other rating inf, as a held-out
    take's own nodes are in the balance) keep it; the prices stay finite, the solve feasible."""
    from dancekit.solve import solve_varied

    R, T = _hub_problem()
    R[:10, 1:] = np.inf
    res = solve_varied(R, T, lam=0.5, max_uses=2, solver=host().get("solver", "cpu"), g=None)
    assert (res.path[:10] == 0).all() and np.isfinite(res.cost)


def test_submatrix_gives_the_costs_among_a_set_of_nodes_dense_and_sparse():
    from dancekit.solve import Transitions

    rng = np.random.default_rng(1)
    for trial in range(30):
        w = int(rng.integers(2, 40))
        T = rng.random((w, w)).astype(np.float32)
        T[rng.random((w, w)) < 0.6] = np.inf
        s, t = np.nonzero(np.isfinite(T))
        dense, sparse = Transitions.dense(T), Transitions.sparse(s, t, T[s, t], w)
        nodes = rng.choice(w, size=int(rng.integers(1, w + 1)), replace=False)
        want = T[np.ix_(nodes, nodes)]
        assert np.array_equal(dense.submatrix(nodes), want), trial
        assert np.array_equal(sparse.submatrix(nodes), want), trial


def test_window_path_is_the_exact_optimum_of_its_window():
    """The repair's small DP against every path of tiny problems: forbidden transitions,
    inf ratings, pins at either end or inside, other costs into some rows."""
    import itertools

    from dancekit.solve import _window_path

    rng = np.random.default_rng(3)
    for trial in range(60):
        m, C = int(rng.integers(2, 6)), int(rng.integers(1, 5))
        R = rng.random((m, C))
        R[rng.random((m, C)) < 0.15] = np.inf
        T = rng.random((C, C)).astype(np.float32)
        T[rng.random((C, C)) < 0.25] = np.inf
        A = rng.random((C, C)).astype(np.float32)
        alt_rows = [k for k in range(1, m) if rng.random() < 0.3]
        pins = {k: int(rng.integers(C)) for k in (0, m - 1, int(rng.integers(m))) if rng.random() < 0.4}
        lam = float(rng.choice([0.0, 0.3, 2.0]))

        def cost(p):
            c = sum(R[k, p[k]] for k in range(m))
            for k in range(1, m):
                t = (A if k in alt_rows else T)[p[k - 1], p[k]]
                c += np.inf if np.isinf(t) else lam * t
            return c

        paths = [p for p in itertools.product(range(C), repeat=m) if all(p[k] == u for k, u in pins.items())]
        best = min((cost(p) for p in paths), default=np.inf)
        got = _window_path(R, T, lam, pins, A, alt_rows)
        if not np.isfinite(best):
            assert got is None, trial
        else:
            assert got is not None and all(got[k] == u for k, u in pins.items()), trial
            assert cost(tuple(got)) == pytest.approx(best, rel=1e-9, abs=1e-9), trial


def test_repair_moves_the_uses_over_the_limit_by_local_re_solves():
    """From a pinned optimum that loops the hub, the repair alone keeps the limit on the
    counted rows: every move is an allowed path, the pins stay (one on a segment the repair
    would otherwise move away from), and the uncounted rows may keep the hub as often as
    they like. solve_varied after two rounds is over the limit without it and not with it."""
    from dancekit.solve import repair_uses, solve_varied

    R, T = _hub_problem()
    n, w = R.shape
    R[:6, 0] = 0.3  # the uncounted rows below prefer node 5, ...
    R[:6, 5] = 0.05
    cpu = host().get("solver", "cpu")
    pins = {12: 0, 20: 7}  # ... and row 20 is pinned to node 7, which nothing else prefers
    start = solve(R, T, lam=0.5, pins=pins, solver=cpu, g=None)
    assert start.path[20] == 7 and (start.path[6:] == 0).sum() > 10
    counted = np.ones(n, dtype=bool)
    counted[:6] = False
    path, solves = repair_uses(R, T, 0.5, start.path, counted, 5, pins={12.0: 0, 20: 7})  # float keys as solve takes
    assert np.bincount(path[counted], minlength=w).max() <= 5 and solves > 0
    assert path[12] == 0 and path[20] == 7
    assert (path[:6] == 5).sum() > 5  # uncounted uses are not limited
    assert np.isfinite(objective(R, T, 0.5, path))  # only allowed transitions
    R, T = _hub_problem()
    cut = solve_varied(R, T, lam=0.5, max_uses=2, solver=cpu, g=None, rounds=2, repair=False)
    assert cut.variety["over"] > 0
    fixed = solve_varied(R, T, lam=0.5, max_uses=2, solver=cpu, g=None, rounds=2)
    assert fixed.variety["over"] == 0 and fixed.variety["repair_solves"] > 0
    assert np.bincount(fixed.path, minlength=w).max() <= fixed.variety["use_limit"]
    assert fixed.cost == pytest.approx(objective(R, T, 0.5, fixed.path))


def test_repair_finds_the_one_way_out_of_a_hub_and_works_on_sparse_graphs():
    """A hub whose only exit is the worst-rated segment: the window's candidates include
    the ends' cheapest ways in and out, so the uses still move; the same on the sparse form
    of the graph, with phrase starts, gives the same path."""
    from dancekit.solve import Transitions, repair_uses

    rng = np.random.default_rng(4)
    n, w = 40, 100
    R = (0.3 + 0.2 * rng.random((n, w))).astype(np.float32)
    R[:, 0], R[:, 99] = 0.05, 0.9
    T = (0.1 + 0.1 * rng.random((w, w))).astype(np.float32)
    T[0, :] = np.inf
    T[0, 0], T[0, 99] = 0.0, 0.1  # the hub loops, or leaves through 99 only
    start = np.zeros(n, dtype=np.int64)  # the hub for the whole song
    rows = np.ones(n, dtype=bool)
    path, _ = repair_uses(R, T, 0.5, start, rows, 4)
    assert np.bincount(path, minlength=w)[0] <= 4 and np.isfinite(objective(R, T, 0.5, path))
    s, t = np.nonzero(np.isfinite(T))
    sparse = Transitions.sparse(s, t, T[s, t], w)
    A = T.copy()
    A[np.isfinite(A)] += 0.05
    alt_s = Transitions.sparse(s, t, A[s, t], w)
    starts = np.array([10, 25])  # an array, as solve takes
    dense_path, _ = repair_uses(R, T, 0.5, start, rows, 4, phrase_starts=starts, phrase_transitions=A)
    sparse_path, _ = repair_uses(R, sparse, 0.5, start, rows, 4, phrase_starts=starts, phrase_transitions=alt_s)
    assert dense_path.tolist() == sparse_path.tolist()
    assert np.bincount(dense_path, minlength=w).max() <= 4


def test_repair_keeps_the_standing_limit_and_a_pinned_use():
    """Moves that would plant the dance's feet beyond the standing limit are not taken
    (without the limit the cheapest moves go to the planted segments), and a use pinned on
    the overused segment stays. With the limit some uses stay over it: the repair takes
    single moves, and the moves left would need swaps."""
    from dancekit.solve import repair_uses

    rng = np.random.default_rng(7)
    n, w = 30, 12
    R = (0.4 + 0.05 * rng.random((n, w))).astype(np.float32)
    R[:, 0] = 0.05  # the hub, feet moving
    R[:, 1:6] = 0.15  # next best: segments that stand
    share = np.zeros(w)
    share[1:6] = 1.0
    T = (0.05 + 0.05 * rng.random((w, w))).astype(np.float32)
    np.fill_diagonal(T, np.inf)  # as a pack's graph: no segment follows itself
    start = solve(R, T, lam=0.5, solver=host().get("solver", "cpu"), g=None).path  # hops between the hub and one more
    rows = np.ones(n, dtype=bool)
    assert np.bincount(start, minlength=w).max() > 5
    free, _ = repair_uses(R, T, 0.5, start, rows, 5, share=share)
    assert share[free].mean() > 0.3  # the cheap moves stand
    held, _ = repair_uses(R, T, 0.5, start, rows, 5, share=share, stand_limit=0.3, pins={7: 0})
    assert share[held].mean() <= 0.3 and held[7] == 0

    def over(p):
        return int(np.maximum(np.bincount(p, minlength=w) - 5, 0).sum())

    assert over(free) == 0 and over(held) < over(start)  # fewer moves are left to it, not none


def _standing_problem(n=40, w=16, seed=9):
    """Half the nodes plant a foot all the time (share 1) and are rated a little better
    (the calm bias of a rating that predicts distance); the other half never do."""
    rng = np.random.default_rng(seed)
    R = (0.3 + 0.05 * rng.random((n, w))).astype(np.float32)
    share = np.zeros(w, dtype=np.float32)
    share[: w // 2] = 1.0
    R[:, : w // 2] -= 0.02
    T = (0.02 * rng.random((w, w))).astype(np.float32)
    np.fill_diagonal(T, np.inf)
    return R, T, share


def test_standing_limit_keeps_the_dance_off_its_planted_feet():
    from dancekit.solve import solve_varied

    R, T, share = _standing_problem()
    cpu = host().get("solver", "cpu")
    free = solve_varied(R, T, lam=0.5, max_uses=4, solver=cpu, g=None)
    assert share[free.path].mean() > 0.9  # with the use limit alone it stands nearly all the time
    assert "standing" not in free.variety
    held = solve_varied(R, T, lam=0.5, max_uses=4, standing=(share, 0.6), solver=cpu, g=None)
    assert share[held.path].mean() <= 0.6
    assert held.variety["standing"] == pytest.approx(share[held.path].mean(), abs=1e-4)
    assert held.variety["standing_limit"] == 0.6 and held.variety["standing_price"] > 0
    assert held.variety["over"] == 0
    assert np.bincount(held.path, minlength=len(share)).max() <= held.variety["use_limit"]
    assert held.cost == pytest.approx(objective(R, T, 0.5, held.path)) and held.cost >= free.cost - 1e-9
    # a limit the dance already keeps changes nothing
    loose = solve_varied(R, T, lam=0.5, max_uses=4, standing=(share, 1.0), solver=cpu, g=None)
    assert loose.path.tolist() == free.path.tolist() and loose.variety["standing_price"] == 0.0
    with pytest.raises(ArgumentError, match="standing"):
        solve_varied(R, T, lam=0.5, max_uses=4, standing=(share[:3], 0.6), solver=cpu, g=None)


def test_standing_shares_count_the_frames_assembly_samples():
    from types import SimpleNamespace

    from dancekit.feet import STANDING_SLACK, standing_limit, standing_shares

    fc = np.zeros((20, 2), dtype=bool)
    fc[0:5, 0] = True  # take 0: frames 0-9
    fc[12:14, 1] = True  # take 1: frames 10-19
    lib = SimpleNamespace(foot_contacts=fc, take_frame_start=np.array([0, 10, 20]),
                          segment_take=np.array([0, 0, 1]),
                          segment_frames=np.array([[0.2, 4.4], [4.6, 9.0], [1.0, 4.0]]))
    share = standing_shares(lib, [0, 1, 2])
    # frames 0..4 of take 0 (all planted), 5..9 (none: frame 5 is rint(4.6)), 11..14 of the library
    assert share.tolist() == [1.0, 0.0, 0.5]
    s, limit = standing_limit(lib, np.array([2, 0]))
    assert s.tolist() == [0.5, 1.0] and limit == pytest.approx(0.75 + STANDING_SLACK)
    assert standing_shares(SimpleNamespace(foot_contacts=None), [0]) is None


def test_repair_on_a_sparse_graph_tries_the_paths_own_neighbours(monkeypatch):
    """On a sparse ring graph (each segment joined to its 6 nearest), the best-rated
    segments of a window seldom join up; the last stage, with the path's own segments'
    cheapest ways as candidates, moves uses the windows could not (24 -> 9 over here), and
    the path keeps to the graph's edges."""
    from dancekit import solve as S
    from dancekit.plugins import host

    rng = np.random.default_rng(2)
    w, n = 300, 80
    at = rng.random(w)
    src, dst, cost = [], [], []
    for a in range(w):
        d = np.abs(at - at[a])
        d = np.minimum(d, 1 - d)
        d[a] = np.inf
        for b in np.argsort(d)[:6]:
            src.append(a)
            dst.append(b)
            cost.append(50 * d[b])
    T = S.Transitions.sparse(np.array(src), np.array(dst), np.array(cost, np.float32), w)
    R = (0.5 + 0.1 * rng.random((n, w))).astype(np.float32)
    solver = host().get("solver", "numpy")
    over = {}
    for on in (False, True):
        monkeypatch.setattr(S, "REPAIR_NEIGHBOURS", on)
        res = S.solve_varied(R, T, lam=0.3, max_uses=3, solver=solver, rounds=2)
        over[on] = res.variety["over"]
        assert np.isfinite(T.cost(res.path[:-1], res.path[1:])).all()
    assert over[True] < over[False]
