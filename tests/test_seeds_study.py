"""evaluate.py seeds: several seeds of a recipe on the same held-out draws, aggregated with rliable."""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import trim_mean

from . import cli

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "agents" / "retired" / "sac_residual_phi_alpha_beta.zip"
FULL = ROOT / "agents" / "retired" / "sac_residual_phi_alpha_beta_full_envelope.zip"


def _evaluate(*args):
    return cli.run("evaluate.py", *args)


@pytest.mark.slow
def test_the_aggregates_and_the_profile_are_rliables_estimators_of_the_runs_scores(tmp_path):
    second = tmp_path / "seed_b.zip"
    shutil.copy(SHIPPED, second)
    out = tmp_path / "seeds.json"
    res = _evaluate("seeds", "--group", "shipped", SHIPPED, second, "--episodes", 6, "--agent-envelope", "--json", out)
    assert res.returncode == 0, res.stderr[-2000:]
    results = json.loads(out.read_text())
    for name, r in results["recipes"].items():
        scores = np.array(r["episode_rms"])
        assert r["iqm"] == pytest.approx(trim_mean(scores.ravel(), 0.25), rel=1e-9)
        assert r["mean"] == pytest.approx(scores.mean(), rel=1e-9)
        assert r["median"] == pytest.approx(np.median(scores), rel=1e-9)
        for stat in ("iqm", "mean", "median"):
            lo, hi = r[f"{stat}_ci95"]
            assert lo <= r[stat] + 1e-12 and r[stat] <= hi + 1e-12
        taus = np.array(results["profile"]["thresholds_deg"])
        np.testing.assert_allclose(results["profile"][name], [(scores <= t).mean() for t in taus], atol=1e-12)
    shipped = np.array(results["recipes"]["shipped"]["episode_rms"])
    np.testing.assert_array_equal(shipped[0], shipped[1])  # the same agent twice flies the same draws alike
    # the runs' scores are the suite's for the same agent on the same draws
    suite = tmp_path / "suite.json"
    res = _evaluate("suite", "--agent", SHIPPED, "--episodes", 6, "--agent-envelope", "--json", suite, "--no-plots")
    assert res.returncode == 0, res.stderr[-2000:]
    mean = json.loads(suite.read_text())["methods"]["sac_residual_phi_alpha_beta"]["mean_episode_rms_error_deg"]
    assert results["recipes"]["shipped"]["mean_episode_rms_per_run"][0] == pytest.approx(mean, rel=1e-12)


@pytest.mark.parametrize(
    "group, words",
    [
        (["one", SHIPPED], "two or more"),
        (["mixed", SHIPPED, FULL], "different env settings"),
        (["inversion", SHIPPED, SHIPPED], "used twice"),
    ],
)
def test_bad_groups_are_refused_in_one_line(tmp_path, group, words):
    res = _evaluate("seeds", "--group", *group, "--episodes", 2, "--json", tmp_path / "x.json")
    assert res.returncode == 2
    assert words in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "x.json").exists()
