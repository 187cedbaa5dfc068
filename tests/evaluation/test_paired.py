"""``evaluation.paired``: paired-by-seed comparisons with intervals, checked against known answers.

The statistics are checked against references that do not share their code: a hand-written
Wilson formula and ``scipy``'s, Newcombe's interval against published worked examples (and an
exact coverage enumeration), McNemar's exact p against a sum of binomial terms, the t-interval
against ``scipy.stats.ttest_1samp``. The comparison is checked on synthetic results CSVs whose
answers are known (identical policies, a constant shift, failures counted at the cap, training
seeds pooled), every bad input is refused with a message naming it, and one small real
benchmark run is compared end to end.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from evaluation import paired
from evaluation.paired import (
    PairingError,
    Settings,
    Target,
    bootstrap_intervals,
    compare,
    load_rows,
    main,
    mcnemar_exact_p,
    newcombe_paired_interval,
    sign_test,
    t_interval,
    two_level_interval,
    wilson_interval,
)
from evaluation.summary import write_csv

Z95 = float(stats.norm.ppf(0.975))


# ------------------------------------------------------------------------------ statistics
def hand_wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    p = k / n
    centre = (2 * n * p + z**2) / (2 * (n + z**2))
    half = z * math.sqrt(z**2 + 4 * n * p * (1 - p)) / (2 * (n + z**2))
    return centre - half, centre + half


@pytest.mark.parametrize(("k", "n"), [(0, 10), (1, 10), (5, 10), (10, 10), (81, 263), (199, 200)])
def test_wilson_matches_the_hand_formula_and_scipy(k, n):
    lo, hi = wilson_interval(k, n)
    hlo, hhi = hand_wilson(k, n)
    ref = stats.binomtest(k, n).proportion_ci(0.95, method="wilson")
    assert lo == pytest.approx(hlo, abs=1e-12) and hi == pytest.approx(hhi, abs=1e-12)
    assert lo == pytest.approx(ref.low, abs=1e-12) and hi == pytest.approx(ref.high, abs=1e-12)


def test_wilson_reproduces_newcombes_published_example():
    # Newcombe (1998), Stat. Med. 17:857, Table I: 81/263, Wilson score 0.2553 to 0.3662.
    lo, hi = wilson_interval(81, 263)
    assert (round(lo, 4), round(hi, 4)) == (0.2553, 0.3662)


def test_wilson_refuses_impossible_counts():
    for k, n in ((1, 0), (-1, 5), (6, 5)):
        with pytest.raises(ValueError):
            wilson_interval(k, n)


@pytest.mark.parametrize(
    ("cells", "expected", "places"),
    [
        # Altman, Machin, Bryant & Gardner, Statistics with Confidence (2000), Table 6.2, as
        # run by biostatUZH::confIntPairedProportion: 0.01148324 to 0.22649268.
        ((14, 5, 0, 22), (0.01148324, 0.22649268), 7),
        # Fagerland, Lydersen & Laake (2017), ch. 8, Cavo et al. (2012), as in the R package
        # contingencytables' tests: -0.0621 (-0.1186 to -0.0046).
        ((59, 6, 16, 80), (-0.1186, -0.0046), 4),
    ],
)
def test_newcombe_reproduces_published_examples(cells, expected, places):
    lo, hi = newcombe_paired_interval(*cells)
    assert round(lo, places) == pytest.approx(expected[0], abs=10**-places)
    assert round(hi, places) == pytest.approx(expected[1], abs=10**-places)


def test_newcombe_is_antisymmetric_in_the_two_sides_and_the_labels():
    for a, b, c, d in [(14, 5, 0, 22), (3, 9, 2, 1), (0, 4, 7, 9), (10, 0, 0, 0), (2, 1, 6, 0)]:
        lo, hi = newcombe_paired_interval(a, b, c, d)
        assert lo <= (b - c) / (a + b + c + d) <= hi
        # Swapping the sides negates the difference; so does swapping success and failure.
        slo, shi = newcombe_paired_interval(a, c, b, d)
        flo, fhi = newcombe_paired_interval(d, c, b, a)
        assert (slo, shi) == pytest.approx((-hi, -lo), abs=1e-12)
        assert (flo, fhi) == pytest.approx((-hi, -lo), abs=1e-12)


def test_newcombe_exact_coverage_is_near_nominal():
    """Brute force: the exact coverage of every table of n = 20 pairs under a few truths."""
    n = 20
    tables = [
        (a, b, c, n - a - b - c)
        for a in range(n + 1)
        for b in range(n + 1 - a)
        for c in range(n + 1 - a - b)
    ]
    ci = {t: newcombe_paired_interval(*t) for t in tables}
    coverages = []
    for probs in [(0.5, 0.2, 0.1, 0.2), (0.8, 0.05, 0.05, 0.1), (0.3, 0.3, 0.1, 0.3)]:
        delta = probs[1] - probs[2]
        cov = 0.0
        for t in tables:
            lo, hi = ci[t]
            if lo <= delta <= hi:
                cov += math.exp(
                    math.lgamma(n + 1)
                    - sum(math.lgamma(x + 1) for x in t)
                    + sum(x * math.log(p) for x, p in zip(t, probs, strict=True))
                )
        coverages.append(cov)
    # Never far below 95 %; conservative where discordant pairs are rare (0.998 at 5 % + 5 %),
    # close to nominal elsewhere (0.955, 0.957): not an interval that is simply wide.
    assert min(coverages) >= 0.95, coverages
    assert sorted(coverages)[:2] == pytest.approx([0.955, 0.957], abs=0.002)


def test_mcnemar_exact_p_is_the_two_sided_binomial_sum():
    for b, c in [(0, 0), (5, 0), (3, 9), (12, 12), (1, 20)]:
        m = b + c
        tail = sum(math.comb(m, i) for i in range(min(b, c) + 1)) / 2**m if m else 0.5
        assert mcnemar_exact_p(b, c) == pytest.approx(min(1.0, 2 * tail), abs=1e-12)


def test_t_interval_matches_scipy():
    rng = np.random.default_rng(3)
    for size in (2, 7, 200):
        x = rng.normal(1.5, 4.0, size)
        ref = stats.ttest_1samp(x, 0.0).confidence_interval(0.95)
        assert t_interval(x) == pytest.approx((ref.low, ref.high), abs=1e-10)
    assert all(math.isnan(v) for v in t_interval([3.0]))
    assert t_interval([2.0, 2.0, 2.0]) == (2.0, 2.0)


def test_bootstrap_is_seeded_reproducible_and_consistent():
    rng = np.random.default_rng(0)
    x = rng.normal(2.0, 3.0, 400)
    a = bootstrap_intervals(x, seed=7)
    assert a == bootstrap_intervals(x, seed=7)  # same seed, same bounds, to the bit
    assert a != bootstrap_intervals(x, seed=8)
    # With 400 normal values the percentile interval of the mean is close to the t-interval.
    t_lo, t_hi = t_interval(x)
    assert a["mean"][0] == pytest.approx(t_lo, abs=0.1) and a["mean"][1] == pytest.approx(
        t_hi, abs=0.1
    )
    assert a["median"][0] < float(np.median(x)) < a["median"][1]
    # The same resamples as a direct implementation of the definition.
    gen = np.random.default_rng(7)
    means = x[gen.integers(0, x.size, size=(10_000, x.size))].mean(axis=1)
    assert a["mean"] == pytest.approx(tuple(np.quantile(means, [0.025, 0.975])), abs=1e-12)
    assert bootstrap_intervals([4.0] * 9)["median"] == (4.0, 4.0)
    assert all(math.isnan(v) for v in bootstrap_intervals([1.0])["mean"])


def test_sign_test_counts_and_p():
    d = [-3, -1, 0, 0, 2, -5, -2, 1, -4, -1]
    fewer, equal, more, p = sign_test(d)
    assert (fewer, equal, more) == (6, 2, 2)
    assert p == pytest.approx(stats.binomtest(6, 8, 0.5).pvalue)
    assert sign_test([0, 0])[3] == 1.0


def test_two_level_interval_with_identical_seeds_is_the_one_seed_t_interval():
    d = np.random.default_rng(1).normal(-0.5, 2.0, 60)
    one = dict(enumerate(d.tolist()))
    est, lo, hi = two_level_interval({"s0": one, "s1": one, "s2": one})
    assert est == pytest.approx(d.mean())
    assert (lo, hi) == pytest.approx(t_interval(d), abs=1e-10)


def test_two_level_interval_adds_the_seed_spread():
    base = np.random.default_rng(2).normal(0.0, 1.0, 50)
    shifts = [-2.0, 0.0, 2.0]
    values = {s: dict(enumerate((base + c).tolist())) for s, c in enumerate(shifts)}
    est, lo, hi = two_level_interval(values)
    # By hand: seed means base.mean() + c, tree means base (the shifts average to 0).
    v_seed, v_tree = np.var(shifts, ddof=1) / 3, np.var(base, ddof=1) / 50
    df = (v_seed + v_tree) ** 2 / (v_seed**2 / 2 + v_tree**2 / 49)
    half = stats.t.ppf(0.975, df) * math.sqrt(v_seed + v_tree)
    assert est == pytest.approx(base.mean())
    assert (lo, hi) == pytest.approx((base.mean() - half, base.mean() + half))


@pytest.mark.parametrize(
    ("seed_sd", "ours_at_least", "naive_below"), [(1.0, 0.92, 0.5), (0.0, 0.95, 0.9)]
)
def test_two_level_interval_covers_where_pooling_the_pairs_does_not(
    seed_sd, ours_at_least, naive_below
):
    """3 seeds x 50 shared trees, 1,000 simulated recipes whose true mean difference is 0.

    Measured: with a seed effect as large as the tree effect, 0.924 against 0.333 for a
    t-interval over the 150 pooled pairs (so with 3 seeds the Welch-Satterthwaite interval falls
    a little short of 95 %); with no seed effect, 0.968 against 0.824 (the pooled pairs also
    miss the tree effect the seeds share).
    """
    rng = np.random.default_rng(4)
    ours = naive = 0
    sims = 1000
    for _ in range(sims):
        x = (
            rng.normal(0.0, seed_sd, 3)[:, None]
            + rng.normal(0.0, 1.0, 50)[None, :]
            + rng.normal(0.0, 1.0, (3, 50))
        )
        _, lo, hi = two_level_interval({s: dict(enumerate(x[s].tolist())) for s in range(3)})
        ours += lo <= 0.0 <= hi
        nlo, nhi = t_interval(x.ravel())
        naive += nlo <= 0.0 <= nhi
    assert ours / sims >= ours_at_least
    assert naive / sims < naive_below


# --------------------------------------------------------------------------- synthetic CSVs
def episode(policy, seed, steps, *, success=1.0, n=15, target="star", **extra):
    """One results.csv row; the initial state is a function of the seed (as in the env)."""
    return {
        "policy": policy,
        "n": n,
        "seed": seed,
        "target": target,
        "max_steps": 100,
        "step_duration": 0.5,
        "distances": "default",
        "initial_tree": "random",
        "initial_lambda2_tree": 0.01 * (seed + 1) + 0.001 * n,
        "initial_lambda2_graph": 1.0 + 0.1 * seed,
        "initial_hull_area": 5.0 + seed,
        "success": success,
        "topology_step": steps if success else math.nan,
        "topology_time": 0.5 * steps if success else math.nan,
        "final_coverage": 10.0 + seed,
        "error": "",
        **extra,
    }


def write(tmp_path: Path, rows, name="results.csv") -> Path:
    path = tmp_path / name
    write_csv(rows, path)
    return path


def ref_steps(seed: int) -> int:
    return 5 + (seed * 7) % 11


def run(rows, tmp_path, **kw):
    return compare(load_rows([write(tmp_path, rows)]), Settings(**{"reference": "star", **kw}))


def test_identical_policies_give_zero_differences(tmp_path):
    rows = [episode(p, s, ref_steps(s)) for p in ("star", "copy") for s in range(30)]
    (r,) = run(rows, tmp_path)
    assert r["pairs"] == 30 and r["dropped"] == 0
    assert r["success_diff"] == 0.0 and r["success_diff_lo"] < 0.0 < r["success_diff_hi"]
    assert r["mcnemar_p"] == 1.0 and r["sign_p"] == 1.0
    assert (r["fewer"], r["equal"], r["more"]) == (0, 30, 0)
    assert r["mean_diff"] == 0.0 and r["mean_diff_t_lo"] == 0.0 == r["mean_diff_t_hi"]
    assert r["mean_diff_boot_lo"] == 0.0 == r["median_diff_boot_hi"]
    assert r["mean_diff_all"] == 0.0


def test_a_constant_shift_is_the_exact_difference(tmp_path):
    rows = [episode("star", s, ref_steps(s)) for s in range(20)]
    rows += [episode("slow", s, ref_steps(s) + 3) for s in range(20)]
    (r,) = run(rows, tmp_path)
    assert r["mean_diff"] == 3.0 and r["median_diff"] == 3.0
    assert (r["mean_diff_t_lo"], r["mean_diff_t_hi"]) == (3.0, 3.0)
    assert (r["mean_diff_boot_lo"], r["mean_diff_boot_hi"]) == (3.0, 3.0)
    assert (r["fewer"], r["equal"], r["more"]) == (0, 0, 20)
    assert r["sign_p"] == pytest.approx(2 * 0.5**20)
    assert r["policy_mean"] - r["ref_mean"] == pytest.approx(3.0)


def test_failures_leave_the_both_section_and_count_at_the_cap_in_all(tmp_path):
    seeds = range(10)
    rows = [episode("star", s, 10) for s in seeds]
    # Fast (8 steps) where it succeeds, fails seeds 0-2 (the hard trees); the rule fails seed 9.
    rows[9] = episode("star", 9, 0, success=0.0)
    rows += [episode("learned", s, 8, success=0.0 if s < 3 else 1.0) for s in seeds]
    (r,) = run(rows, tmp_path)
    assert (r["both_succeed"], r["policy_only"], r["ref_only"], r["neither"]) == (6, 1, 3, 0)
    assert r["success"] == 0.7 and r["ref_success"] == 0.9
    assert (r["success_diff_lo"], r["success_diff_hi"]) == newcombe_paired_interval(6, 1, 3, 0)
    assert r["mcnemar_p"] == pytest.approx(mcnemar_exact_p(1, 3))
    # Both succeeded: seeds 3-8, each 8 - 10 = -2.
    assert r["metric_pairs"] == 6 and r["mean_diff"] == -2.0
    # All pairs, failures at max_steps = 100: seeds 0-2 +90, 3-8 -2, seed 9 (rule failed) -92.
    assert r["metric_pairs_all"] == 10
    assert r["mean_diff_all"] == pytest.approx((3 * 90 - 6 * 2 - 92) / 10)
    assert (r["fewer_all"], r["equal_all"], r["more_all"]) == (7, 0, 3)
    assert r["fail_value"] == "cap (max_steps)"
    # In seconds the cap is max_steps * step_duration.
    (t,) = run(rows, tmp_path, metric="time")
    assert t["mean_diff_all"] == pytest.approx(0.5 * r["mean_diff_all"])
    # A given fail value.
    (g,) = run(rows, tmp_path, fail_value=50.0)
    assert g["mean_diff_all"] == pytest.approx((3 * 40 - 6 * 2 - 42) / 10)


def test_recorded_metrics_and_undefined_values_are_counted(tmp_path):
    rows = [episode("star", s, 10) for s in range(6)]
    rows += [episode("other", s, 10, final_coverage=12.0 + s) for s in range(6)]
    (r,) = run(rows, tmp_path, metric="coverage")
    assert r["metric"] == "final_coverage" and r["fail_value"] == "recorded value"
    assert r["mean_diff"] == pytest.approx(2.0) and r["mean_diff_all"] == pytest.approx(2.0)
    rows[7]["final_coverage"] = math.nan
    (r,) = run(rows, tmp_path, metric="coverage")
    assert r["metric_pairs"] == 5 and r["metric_undefined"] == 1
    assert r["metric_pairs_all"] == 5 and r["metric_undefined_all"] == 1


def test_unpaired_and_raised_episodes_are_dropped_and_reported(tmp_path, capsys):
    rows = [episode("star", s, 10) for s in range(12)]
    rows += [episode("other", s, 9) for s in range(2, 14)]
    rows[5] = {"policy": "star", "n": 15, "seed": 5, "distances": "default", "error": "boom"}
    path = write(tmp_path, rows)
    (r,) = compare(load_rows([path]), Settings("star"))
    assert r["pairs"] == 9 and r["dropped"] == 5
    assert "2 seed not in the reference (12-13 (2))" in r["dropped_why"]
    assert "2 seed not in other (0-1 (2))" in r["dropped_why"]
    assert "1 episode raised (reference) (5)" in r["dropped_why"]
    assert main([str(path), "--reference", "star"]) == 0
    out = capsys.readouterr()
    assert "dropped 5 pair(s) of other at N = 15" in out.err
    assert "Dropped pairs: other N = 15:" in out.out


def training_seed_rows(shifts, seeds=range(40)):
    rows = [episode("star", s, ref_steps(s)) for s in seeds]
    for i, c in enumerate(shifts):
        rows += [episode(f"ppo:runs/s{i}.zip", s, ref_steps(s) + c + (s % 3 - 1)) for s in seeds]
    return rows


def test_training_seeds_get_a_row_each_and_a_pooled_row(tmp_path):
    rows = training_seed_rows([-1, 0, 2])
    groups = {"recipe": ("ppo:runs/s*.zip",)}
    out = run(rows, tmp_path, groups=groups, targets=(Target.parse("steps_diff<=0"),))
    assert [r["policy"] for r in out] == [
        "ppo:runs/s0.zip",
        "ppo:runs/s1.zip",
        "ppo:runs/s2.zip",
        "pooled (3 seeds)",
    ]
    assert all(r["group"] == "recipe" for r in out)
    seeds, pooled = out[:3], out[3]
    # Each seed row is that policy's own comparison.
    for i, r in enumerate(seeds):
        (alone,) = run(rows, tmp_path, policies=(f"ppo:runs/s{i}.zip",))
        assert {
            k: v for k, v in r.items() if k not in ("group", "meets", "missed")
        } == pytest.approx(
            {k: v for k, v in alone.items() if k not in ("group", "meets", "missed")}, nan_ok=True
        )
    wobble = np.mean([s % 3 - 1 for s in range(40)])  # the per-tree part of every seed
    assert [r["mean_diff"] for r in seeds] == pytest.approx([-1 + wobble, wobble, 2 + wobble])
    assert [r["meets"] for r in seeds] == [True, True, False]
    assert pooled["seeds_meeting"] == 2
    assert pooled["mean_diff"] == pytest.approx(1 / 3 + wobble)
    assert pooled["pairs"] == 120 and pooled["more"] == sum(r["more"] for r in seeds)
    values = {
        i: {s: ref_steps(s) + c + (s % 3 - 1) - ref_steps(s) for s in range(40)}
        for i, c in enumerate([-1, 0, 2])
    }
    _, lo, hi = two_level_interval(values)
    assert (pooled["mean_diff_t_lo"], pooled["mean_diff_t_hi"]) == pytest.approx((lo, hi))
    # Three spread-out seeds: far wider than any one seed's interval.
    assert hi - lo > 3 * (seeds[0]["mean_diff_t_hi"] - seeds[0]["mean_diff_t_lo"])
    assert pooled["success"] == 1.0
    # Never zero width: it covers every seed's own Wilson interval.
    assert pooled["success_lo"] == pytest.approx(seeds[0]["success_lo"])
    text = paired.markdown(
        out, Settings("star", groups=groups, targets=(Target.parse("steps_diff<=0"),))
    )
    assert "recipe: pooled (3 seeds)" in text and "2/3 seeds; pooled no (steps_diff<=0)" in text


def test_identical_training_seeds_pool_to_the_one_seed_interval(tmp_path):
    out = run(training_seed_rows([1, 1, 1]), tmp_path, groups={"r": ("ppo:runs/s*.zip",)})
    one, pooled = out[0], out[3]
    assert pooled["mean_diff"] == pytest.approx(one["mean_diff"])
    assert (pooled["mean_diff_t_lo"], pooled["mean_diff_t_hi"]) == pytest.approx(
        (one["mean_diff_t_lo"], one["mean_diff_t_hi"])
    )


def test_a_seed_that_never_succeeds_leaves_the_pooled_both_section_undefined(tmp_path):
    rows = training_seed_rows([0, 1, 2], seeds=range(12))
    rows = [
        {**r, "success": 0.0, "topology_step": math.nan} if r["policy"].endswith("s2.zip") else r
        for r in rows
    ]
    out = run(rows, tmp_path, groups={"r": ("ppo:*",)})
    pooled = out[3]
    assert out[2]["success"] == 0.0 and out[2]["metric_pairs"] == 0
    assert math.isnan(pooled["mean_diff"]) and math.isnan(pooled["mean_diff_t_lo"])
    # Over all pairs the failing seed counts at the cap (100 steps), so the pooled mean is defined.
    expected = np.mean([out[0]["mean_diff_all"], out[1]["mean_diff_all"], out[2]["mean_diff_all"]])
    assert pooled["mean_diff_all"] == pytest.approx(expected)
    assert 0.0 <= pooled["success_lo"] <= pooled["success"] <= pooled["success_hi"] <= 1.0
    assert -1.0 <= pooled["success_diff_lo"] < pooled["success_diff_hi"] <= 1.0


# ------------------------------------------------------------------------------ bad input
def base_rows():
    return [episode(p, s, ref_steps(s)) for p in ("star", "other") for s in range(5)]


@pytest.mark.parametrize(
    ("mutate", "settings", "message"),
    [
        (None, {"reference": "nope"}, "unknown reference policy 'nope'"),
        (None, {"policies": ("ghost",)}, "unknown policy 'ghost'"),
        (None, {"policies": ("star",)}, "policy 'star' is the reference"),
        (None, {"metric": "no_such_column"}, "no 'no_such_column' column"),
        (None, {"metric": "coverage", "fail_value": "cap"}, "has no cap"),
        (None, {"fail_value": "sometimes"}, "is not 'cap', 'recorded' or a number"),
        (None, {"sizes": (30,)}, "has no episodes at N = 30"),
        (None, {"targets": (Target.parse("speed>=1"),)}, "'speed' is not a numeric result column"),
        (None, {"groups": {"g": ("ppo:*",)}}, "'ppo:*' matches no policy"),
        (None, {"groups": {"g": ("other",)}}, "has 1 member"),
        (None, {"groups": {"g": ("star", "other")}}, "contains the reference"),
        (None, {"confidence": 1.5}, "confidence must be in (0, 1)"),
        (None, {"bootstrap": 0}, "bootstrap resamples must be >= 1"),
        (lambda rs: [r for r in rs if r["policy"] == "star"], {}, "nothing to compare"),
        (lambda rs: rs + [episode("other", 3, 4)], {}, "has seed 3 twice"),
        (lambda rs: [{**r, "seed": r["seed"] + 100 * (r["policy"] == "other")} for r in rs], {},
         "share no seed (policy seeds 100-104 (5), reference seeds 0-4 (5))"),
        (lambda rs: [{**r, "target": "path"} if r["policy"] == "other" else r for r in rs], {},
         "pursues target 'path' but the reference 'star' pursues 'star'"),
        (lambda rs: [{**r, "max_steps": 200} if r["policy"] == "other" else r for r in rs], {},
         "max_steps differs"),
        (lambda rs: [{**r, "initial_lambda2_tree": 0.5} if r["policy"] == "other" else r
                     for r in rs], {}, "do not start from the same state: initial_lambda2_tree"),
        (lambda rs: [{**r, "success": 0.5} if r["policy"] == "other" else r for r in rs], {},
         "success = '0.5' is not 0 or 1"),
        (lambda rs: [{**r, "topology_step": "fast"} if r["policy"] == "other" else r for r in rs],
         {}, "topology_step = 'fast' is not a number"),
        (lambda rs: [{**r, "success": math.nan} if r["policy"] == "other" else r for r in rs], {},
         "success is defined for one side's episodes and not the other's"),
        (lambda rs: [{**r, "error": "x"} if r["policy"] == "other" else r for r in rs], {},
         "every common seed raised"),
        (lambda rs: [{**r, "n": 30} if r["policy"] == "other" else r for r in rs], {},
         "reference 'star' has no episodes at N = 30"),
    ],
)  # fmt: skip
def test_bad_input_is_refused_naming_the_fault(tmp_path, mutate, settings, message):
    rows = base_rows()
    if mutate is not None:
        rows = mutate(rows)
    with pytest.raises(PairingError) as info:
        run(rows, tmp_path, **settings)
    assert message in str(info.value)


def test_a_metric_column_missing_from_one_csv_is_refused(tmp_path):
    a = write(tmp_path, [episode("star", s, 5) for s in range(3)], "a.csv")
    rows = [episode("other", s, 5) for s in range(3)]
    for r in rows:
        del r["topology_step"]
    b = write(tmp_path, rows, "b.csv")
    with pytest.raises(PairingError, match=r"b\.csv:2 \(other\): no 'topology_step' column"):
        compare(load_rows([a, b]), Settings("star"))


def test_the_same_run_in_two_csvs_is_a_duplicate(tmp_path):
    a = write(tmp_path, base_rows(), "a.csv")
    b = write(tmp_path, [episode("other", 0, 5)], "b.csv")
    with pytest.raises(PairingError, match=r"seed 0 twice \(.*a\.csv:7 and .*b\.csv:2\)"):
        compare(load_rows([a, b]), Settings("star"))


def test_groups_may_not_share_a_policy(tmp_path):
    rows = training_seed_rows([0, 1, 2])
    groups = {
        "a": ("ppo:runs/s0.zip", "ppo:runs/s1.zip"),
        "b": ("ppo:runs/s1.zip", "ppo:runs/s2.zip"),
    }
    with pytest.raises(PairingError, match="is in groups 'a' and 'b'"):
        run(rows, tmp_path, groups=groups)


def test_mismatched_targets_compare_when_allowed_and_are_labelled(tmp_path):
    rows = [{**r, "target": "path"} if r["policy"] == "other" else r for r in base_rows()]
    out = run(rows, tmp_path, allow_target_mismatch=True)
    assert out[0]["target"] == "path" and out[0]["ref_target"] == "star"
    assert "other (target path)" in paired.markdown(out, Settings("star"))


@pytest.mark.parametrize(
    ("text", "message"),
    [("success=1", "is not NAME OP VALUE"), ("success>=high", "'high' is not a number")],
)
def test_bad_targets_are_refused(text, message):
    with pytest.raises(PairingError, match=message):
        Target.parse(text)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["missing.csv", "--reference", "star"], "no results CSV at 'missing.csv'"),
        (["{tmp}/empty.csv", "--reference", "star"], "holds no rows"),
        (["{tmp}/nopolicy.csv", "--reference", "star"], "has no 'policy' column"),
        (
            ["{tmp}/ok.csv", "--reference", "star", "--group", "g=a", "--group", "g=b"],
            "given twice",
        ),
    ],
)
def test_cli_exits_2_with_the_message(tmp_path, capsys, args, message):
    (tmp_path / "empty.csv").write_text("policy,n,seed\n")
    (tmp_path / "nopolicy.csv").write_text("n,seed\n15,0\n")
    write(tmp_path, base_rows(), "ok.csv")
    assert main([a.format(tmp=tmp_path) for a in args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and message in err and "Traceback" not in err


def test_cli_writes_csv_markdown_and_json(tmp_path, capsys):
    path = write(tmp_path, training_seed_rows([0, 1, -1], seeds=range(10)))
    out_csv, md, js = tmp_path / "p.csv", tmp_path / "p.md", tmp_path / "p.json"
    group = "recipe=ppo:runs/s0.zip,ppo:runs/s1.zip,ppo:runs/s2.zip"
    args = [str(path), "--reference", "star", "--group", group, "--target", "success>=0.98",
            "--csv-out", str(out_csv), "--md", str(md), "--json", str(js),
            "--bootstrap", "2000"]  # fmt: skip
    assert main(args) == 0
    printed = capsys.readouterr().out
    assert md.read_text().strip() == printed.strip()
    with out_csv.open(newline="") as f:
        rows = list(csv.DictReader(f))
    assert [r["policy"] for r in rows][-1] == "pooled (3 seeds)"
    doc = json.loads(js.read_text())
    assert doc["settings"]["bootstrap"] == 2000 and doc["settings"]["targets"] == ["success>=0.98"]
    assert len(doc["rows"]) == 4 and doc["rows"][3]["seeds_meeting"] == 3
    assert "B = 2,000, numpy default_rng seed 0" in printed


def test_every_pair_set_is_reproducible_bit_for_bit(tmp_path):
    rows = training_seed_rows([1, -1, 0], seeds=range(15))
    a = run(rows, tmp_path, groups={"r": ("ppo:*",)})
    b = run(list(reversed(rows)), tmp_path, groups={"r": ("ppo:*",)})
    assert {r["policy"]: r.get("mean_diff_boot_lo") for r in a} == {
        r["policy"]: r.get("mean_diff_boot_lo") for r in b
    }


# ----------------------------------------------------------------------- one real benchmark
def test_a_real_benchmark_run_star_rule_against_line_and_planner(tmp_path, capsys):
    """The star rule against the line rule and the (centralised) planner on N = 15, 10 seeds."""
    from evaluation.benchmark import run_benchmark

    res = run_benchmark(
        ["star", "line", "planner"],
        [15],
        10,
        tmp_path / "bench",
        workers=1,
        plots=False,
        progress=False,
        stop_at="topology",
    )
    assert not res.errors
    csv_path = str(res.csv_path)
    # The line rule pursues a path: its steps to the topology are not steps to the star.
    assert main([csv_path, "--reference", "star", "--policies", "line"]) == 2
    assert "pursues target 'path'" in capsys.readouterr().err
    # On the star task, the planner against the rule: the rule is faster on every tree.
    out_csv = tmp_path / "paired.csv"
    assert (
        main([csv_path, "--reference", "star", "--policies", "planner", "--csv-out", str(out_csv)])
        == 0
    )
    with out_csv.open(newline="") as f:
        (r,) = list(csv.DictReader(f))
    assert int(r["pairs"]) == 10 and float(r["success_diff"]) == 0.0
    assert float(r["mean_diff"]) > 0 and float(r["mean_diff_t_lo"]) > 0
    assert float(r["mean_diff_boot_lo"]) > 0 and float(r["median_diff"]) > 0
    assert int(r["more"]) > int(r["fewer"]) and float(r["sign_p"]) < 0.05
    # With the mismatch allowed the line row is produced and labelled with its target.
    assert main([csv_path, "--reference", "star", "--allow-target-mismatch"]) == 0
    printed = capsys.readouterr().out
    assert "| line (target path) | 15 | 10 |" in printed and "| planner | 15 | 10 |" in printed
