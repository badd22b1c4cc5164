"""models.csv: the REML fit against statsmodels' MixedLM, a known effect recovered, refusals.

statsmodels (a dev dependency) fits the same design matrix with the same grouping and REML; it
must agree on the REML likelihood itself (to a constant, at any variance ratio), on its maximum,
the fixed effects and the variance components. It is the reference, not the implementation,
because it takes seconds per item at a thousand participants (bench/bench_analysis.py).

Its optimizer stops earlier than ours (our REML likelihood at our estimates is the higher one),
so estimates agree to its tolerance, about 1e-4 relative in the variances. Standard errors are
lme4's, sigma^2 (X' V^-1 X)^-1, checked exactly against that formula summed participant by
participant over statsmodels' own per-group design, and to 1e-4 against statsmodels' (which
inverts a numerical Hessian over all parameters).
"""

from __future__ import annotations

import warnings

import numpy as np
import pandas as pd
import pytest
from statsmodels.regression.mixed_linear_model import MixedLM, MixedLMParams

from analysis import COMPOSITE, fit_models, load, synthetic_export
from analysis.mixed_models import MODELS_COLUMNS, VARIANCES, RandomIntercept, design
from tests.analysis.tidy_values import tidy_from_values

PLANNERS = ("multimodal", "lidar", "move_base")
SCENARIOS = ("one_person", "two_person")
TERMS = [
    "(Intercept)",
    "planner[lidar]",
    "planner[move_base]",
    "scenario[two_person]",
    "planner[lidar]:scenario[two_person]",
    "planner[move_base]:scenario[two_person]",
]


def statsmodels_fit(block: pd.DataFrame, planners=PLANNERS, scenarios=SCENARIOS):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # its boundary and convergence chatter
        model = MixedLM(
            block["value"].to_numpy(float),
            design(block, planners, scenarios),
            groups=block["participant"].astype(str).to_numpy(),
        )
        return model.fit(reml=True)


def reml_loglike(reference, ratio: float) -> float:
    """statsmodels' REML log-likelihood, fixed effects and scale profiled out, at a ratio."""
    params = MixedLMParams.from_components(
        fe_params=np.zeros(reference.model.k_fe), cov_re=np.array([[ratio]])
    )
    return float(reference.model.loglike(params, profile_fe=True))


def lme4_standard_errors(reference, ratio: float, scale: float) -> np.ndarray:
    """sqrt(diag(sigma^2 (X' V^-1 X)^-1)), V = I + ratio J, participant by participant."""
    model = reference.model
    information = np.zeros((model.k_fe, model.k_fe))
    for x in model.exog_li:
        v = np.eye(len(x)) + ratio * np.ones((len(x), len(x)))
        information += x.T @ np.linalg.solve(v, x)
    return np.sqrt(np.diag(scale * np.linalg.inv(information)))


def assert_same_fit(rows: pd.DataFrame, reference) -> None:
    fixed = rows[~rows["term"].isin(VARIANCES)].set_index("term")
    variances = rows.set_index("term")["estimate"]
    ratio = variances["var(participant)"] / variances["var(residual)"]
    theirs = reference.cov_re.iloc[0, 0] / reference.scale
    assert reml_loglike(reference, ratio) >= reml_loglike(reference, theirs) - 1e-9
    assert list(fixed.index) == list(reference.fe_params.index)
    assert fixed["estimate"].to_numpy() == pytest.approx(
        reference.fe_params.to_numpy(), rel=1e-6, abs=1e-7
    )
    se = fixed["se"].to_numpy()
    assert se == pytest.approx(
        lme4_standard_errors(reference, ratio, variances["var(residual)"]), rel=1e-9
    )
    assert se == pytest.approx(reference.bse_fe.to_numpy(), rel=1e-4)
    assert variances["var(residual)"] == pytest.approx(reference.scale, rel=2e-4)
    assert variances["var(participant)"] == pytest.approx(
        reference.cov_re.iloc[0, 0], rel=2e-4, abs=1e-8
    )


def test_the_reml_likelihood_is_statsmodels_to_a_constant(synthetic):
    block = synthetic.means[synthetic.means["item"] == "q1"]
    reference = statsmodels_fit(block)
    x = design(block, PLANNERS, SCENARIOS).to_numpy()
    ours = RandomIntercept(block["value"].to_numpy(), x, block["participant"].to_numpy())
    offsets = [
        reml_loglike(reference, ratio) + 0.5 * ours.deviance(ratio)
        for ratio in (0.01, 0.1, 0.5, 1.0, 4.0)
    ]
    assert offsets == pytest.approx([offsets[0]] * 5, rel=0, abs=1e-9)


def generated(
    participants: int, effects: dict[tuple[str, str], float], seed: int, sd_person: float = 0.5
) -> pd.DataFrame:
    """Trial values from the model itself: 3 + the cell's effect + a participant intercept
    (sd ``sd_person``) + residual noise (sd 0.4), two trials per cell."""
    rng = np.random.default_rng(seed)
    person = rng.normal(0, sd_person, participants)
    rows = [
        {"scenario": s, "planner": p, "participant": f"P{i:03d}", "item": "q1",
         "coded": 3 + effects.get((p, s), 0.0) + person[i] + rng.normal(0, 0.4)}
        for i in range(participants)
        for s in SCENARIOS
        for p in PLANNERS
        for _ in range(2)
    ]  # fmt: skip
    return pd.DataFrame(rows)


@pytest.fixture(scope="module")
def synthetic():
    return load(synthetic_export(participants=24, repetitions=2, seed=5))


def test_every_item_and_the_composite_is_statsmodels_mixedlm(synthetic):
    models = fit_models(synthetic)
    assert list(models.columns) == MODELS_COLUMNS
    assert list(pd.unique(models["item"])) == [*synthetic.items, COMPOSITE]
    for item, rows in models.groupby("item", sort=False):
        assert list(rows["term"]) == [*TERMS, *VARIANCES]
        assert (rows["n_obs"] == 24 * 6).all() and (rows["n_groups"] == 24).all()
        assert rows["converged"].all() and (rows["note"] == "").all()
        block = synthetic.means[synthetic.means["item"] == item]
        assert_same_fit(rows, statsmodels_fit(block))
        fixed = rows[rows["term"].isin(TERMS)]
        half = 1.959963984540054 * fixed["se"]
        assert fixed["ci_low"].to_numpy() == pytest.approx((fixed["estimate"] - half).to_numpy())
        assert fixed["ci_high"].to_numpy() == pytest.approx((fixed["estimate"] + half).to_numpy())
        assert fixed["z"].to_numpy() == pytest.approx((fixed["estimate"] / fixed["se"]).to_numpy())


def test_an_unbalanced_study_is_statsmodels_too(synthetic):
    """Participants missing whole cells: the sums per participant differ in size."""
    frame = synthetic.frame
    gone = frame["participant"].isin(["P01", "P02"]) & (frame["planner"] == "lidar")
    gone |= (frame["participant"] == "P03") & (frame["scenario"] == "two_person")
    export = frame[~gone].astype({c: str for c in ("participant", "scenario", "planner")})
    data = load(export, planners=PLANNERS)
    models = fit_models(data)
    rows = models[models["item"] == COMPOSITE]
    assert rows["n_obs"].iloc[0] == 24 * 6 - 2 * 2 - 3
    assert_same_fit(rows, statsmodels_fit(data.means[data.means["item"] == COMPOSITE]))


def test_a_known_planner_effect_is_recovered_within_its_interval():
    effects = {("lidar", "one_person"): -0.5, ("move_base", "one_person"): -1.0}
    effects |= {("lidar", "two_person"): -0.5, ("move_base", "two_person"): -1.6}
    data = tidy_from_values(generated(300, effects, seed=9), PLANNERS, SCENARIOS)
    rows = fit_models(data).set_index("term")
    truth = {
        "(Intercept)": 3.0,
        "planner[lidar]": -0.5,
        "planner[move_base]": -1.0,
        "scenario[two_person]": 0.0,
        "planner[lidar]:scenario[two_person]": 0.0,
        "planner[move_base]:scenario[two_person]": -0.6,
    }
    for term, value in truth.items():
        row = rows.loc[term]
        assert row["ci_low"] < value < row["ci_high"], term
        assert abs(row["estimate"] - value) < 0.1, term
    assert rows.loc["planner[move_base]:scenario[two_person]", "p"] < 1e-6
    # means of two trials: residual variance 0.4^2 / 2, participant variance 0.5^2
    assert rows.loc["var(residual)", "estimate"] == pytest.approx(0.08, rel=0.15)
    assert rows.loc["var(participant)", "estimate"] == pytest.approx(0.25, rel=0.2)


def test_one_scenario_drops_the_scenario_terms():
    frame = generated(30, {("move_base", "one_person"): -1.0}, seed=3)
    frame = frame[frame["scenario"] == "one_person"]
    data = tidy_from_values(frame, PLANNERS, ("one_person",))
    rows = fit_models(data)
    assert list(rows["term"]) == ["(Intercept)", "planner[lidar]", "planner[move_base]", *VARIANCES]
    assert_same_fit(rows, statsmodels_fit(data.means, scenarios=("one_person",)))


def test_no_participant_variance_is_a_singular_fit_said_in_the_note():
    """Every participant's mean over the cells is the same: the REML estimate is on the
    boundary, and the fit is ordinary least squares."""
    rng = np.random.default_rng(1)
    rows = []
    for i in range(20):
        offsets = rng.normal(0, 0.5, 3)
        offsets -= offsets.mean()
        for planner, offset in zip(PLANNERS, offsets, strict=True):
            rows.append({"scenario": "one_person", "planner": planner, "participant": f"P{i}",
                         "item": "q1", "coded": 3 + offset})  # fmt: skip
    data = tidy_from_values(pd.DataFrame(rows), PLANNERS, ("one_person",))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # nothing may reach the analyst's terminal
        models = fit_models(data).set_index("term")
    assert models.loc["var(participant)", "estimate"] == 0
    assert models["note"].str.startswith("participant variance estimated as 0").all()
    assert models["converged"].all()
    ols = np.linalg.lstsq(design(data.means, PLANNERS, ("one_person",)), data.means["value"])[0]
    assert models["estimate"].iloc[:3].to_numpy() == pytest.approx(ols)


@pytest.mark.parametrize(
    ("keep", "note"),
    [
        (lambda f: f["participant"] == "P000", "a random intercept needs 2 or more participants"),
        (
            lambda f: ~((f["planner"] == "lidar") & (f["scenario"] == "two_person")),
            "the planner x scenario design has rank 5 < 6 terms",
        ),
    ],
)
def test_a_model_that_cannot_be_fitted_keeps_its_rows_with_the_reason(keep, note):
    frame = generated(5, {}, seed=2)
    data = tidy_from_values(frame[keep(frame)], PLANNERS, SCENARIOS)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        models = fit_models(data)
    assert len(models) > len(VARIANCES)
    assert models["note"].str.startswith(note).all()
    assert models[["estimate", "se", "p", "ci_low", "ci_high"]].isna().all().all()
    assert not models["converged"].any()


def test_identical_values_are_refused_not_fitted():
    frame = generated(6, {}, seed=2).assign(coded=4.0)
    models = fit_models(tidy_from_values(frame, PLANNERS, SCENARIOS))
    assert set(models["note"]) == {"every value is the same: nothing to model"}
