"""Discovery: recovery of a known formula, seed reproducibility, the front, refit and export."""

import json

import numpy as np
import pytest

from approxlab.discovery import (
    DiscoveryResult,
    FrontMember,
    discover,
    fit_parameters,
    pareto_front,
    plot_front,
)
from approxlab.errors import ApproxlabError
from approxlab.models.expression import ExpressionModel

R, MU = np.meshgrid(np.linspace(0, 1, 12), np.linspace(0, 1, 12), indexing="ij")
TRUTH = ExpressionModel("r * exp2(-5 * mu)", ("r", "mu"))
TARGET = TRUTH.eval([], {"r": R, "mu": MU})


@pytest.fixture(scope="module")
def run() -> DiscoveryResult:
    # A small search (about 2 s) for the tests of the result's properties.
    return discover({"r": R, "mu": MU}, TARGET, seed=1, generations=10, population=60)


def _recovered(result: DiscoveryResult) -> bool:
    # Numerically equivalent on a finer test grid that the search never saw; 1e-7 is far below
    # any approximation error (the next-best structure is off by > 1e-2) and above the
    # least-squares refit's convergence tolerance. r * exp2(-5 mu) costs 3 ops.
    best = result.best()
    r, mu = np.meshgrid(np.linspace(0, 1, 37), np.linspace(0, 1, 41), indexing="ij")
    model = best.model(("r", "mu"))
    found = model.eval(model.start, {"r": r, "mu": mu})
    error = np.max(np.abs(found - TRUTH.eval([], {"r": r, "mu": mu})))
    return bool(error < 1e-7 and best.complexity <= 3)


@pytest.mark.slow
def test_recovers_the_generating_formula():
    # GP is stochastic, and which seeds succeed differs between machines: numpy's SIMD exp2 and
    # the BLAS kernels under the constant refits differ in the last bits between CPUs (AVX-512
    # vs AVX2), and the search amplifies that. (A seed picked on one machine failed on
    # another.) At this budget about 3 searches in 8 recover the formula on a Zen 3 machine
    # (measured over seeds 0-7), so the test restarts with the next seed, up to 12 searches
    # (~7 s each): with p = 3/8 the chance that all fail is 0.4 %.
    operators = ("add", "sub", "mul", "exp2")
    for seed in range(12):
        result = discover({"r": R, "mu": MU}, TARGET, seed=seed, generations=20, population=150,
                          operators=operators)  # fmt: skip
        if _recovered(result):
            return
    pytest.fail(f"none of 12 searches recovered {TRUTH.formula}; last best {result.best()}")


def test_same_seed_same_result_other_seed_other_search(run):
    again = discover({"r": R, "mu": MU}, TARGET, seed=1, generations=10, population=60)
    assert again.front == run.front and again.evaluations == run.evaluations
    other = discover({"r": R, "mu": MU}, TARGET, seed=2, generations=3, population=60)
    assert other.front != run.front


def test_front_is_pareto_and_members_export(run, tmp_path):
    errors = [m.error for m in run.front]
    costs = [m.complexity for m in run.front]
    assert costs == sorted(set(costs)) and errors == sorted(errors, reverse=True)
    for member in run.front:
        model = member.model(("r", "mu"))
        value = model.eval(model.start, {"r": R, "mu": MU})
        assert np.sqrt(np.mean((value - TARGET) ** 2)) == pytest.approx(member.error, rel=1e-9)
        assert model.op_count() == member.complexity
        assert "float discovered(float r, float mu)" in member.glsl(("r", "mu"))
    path = plot_front(run, tmp_path / "front.png", references={"x": (5, 0.1)})
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_pareto_front_filters_dominated_members():
    members = [
        FrontMember("a", 1.0, 3),
        FrontMember("b", 0.5, 3),
        FrontMember("c", 0.7, 5),  # dominated by b
        FrontMember("d", 0.1, 8),
        FrontMember("e", 2.0, 0),
    ]
    assert [m.formula for m in pareto_front(members)] == ["e", "b", "d"]


def test_front_member_refits_through_the_engine_path():
    # a perturbed constant of the true structure: the refit must return to -5
    member = FrontMember("r * exp2(-4.0 * mu)", 0.0, 3)
    model = member.model(("r", "mu"))
    fit = fit_parameters(
        lambda p: (model.eval(p, {"r": R, "mu": MU}) - TARGET).ravel(),
        model.start,
        names=model.param_names,
    )
    assert model.param_names == ("c0",)
    assert np.allclose(fit.x, [-5.0], atol=1e-6)


def test_time_budget_stops_the_search():
    res = discover(
        {"r": R, "mu": MU}, TARGET, seed=0, generations=10_000, population=20, time_budget_s=0.3
    )
    assert res.stopped_by == "time-budget" and res.generations < 10_000


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"operators": ("exp2",)}, "binary operator"),
        ({"operators": ("add", "tan")}, "'operators' parameter"),
        ({"population": 2}, "'population' parameter"),
        ({"time_budget_s": 0.0}, "'time_budget_s' parameter"),
        ({"seed": 1.5}, "'seed' parameter"),
    ],
)
def test_bad_arguments(kwargs, match):
    with pytest.raises(ApproxlabError, match=match):
        discover({"r": R, "mu": MU}, TARGET, generations=1, **kwargs)


def test_bad_data():
    with pytest.raises(ApproxlabError, match="finite"):
        discover({"r": R}, np.full(R.shape, np.nan), generations=1)
    with pytest.raises(ApproxlabError, match="function name"):
        discover({"exp": R}, TARGET, generations=1)


def test_cli_discover_end_to_end(tmp_path):
    from typer.testing import CliRunner

    from approxlab.cli import app
    from approxlab.domain import Domain
    from approxlab.tables import tabulate, write_dataset

    node = {"size": 12, "sampling": "node"}  # the same grid as R, MU above
    axes = Domain.from_dict({"axes": [{"name": "r", **node}, {"name": "mu", **node}]})
    ds = tabulate(lambda r, mu: {"y": r * np.exp2(-5 * mu)}, axes, {"what": "synthetic"})
    table = write_dataset(ds, tmp_path / "t.nc")
    args = [str(table), "--var", "y", "--out", str(tmp_path / "o"), "--seed", "1"]
    result = CliRunner().invoke(
        app, ["discover", *args, "--generations", "10", "--population", "60"]
    )
    assert result.exit_code == 0, result.output
    front = json.loads((tmp_path / "o" / "front.json").read_text())["front"]
    # the command runs exactly the library's search on the table's grid
    r, mu = np.meshgrid(ds["r"].values, ds["mu"].values, indexing="ij")
    same = discover({"r": r, "mu": mu}, ds["y"].values, seed=1, generations=10, population=60)
    assert [FrontMember(**m) for m in front] == list(same.front)
    assert "float y_" in (tmp_path / "o" / "front.glsl").read_text()
    bad = CliRunner().invoke(app, ["discover", str(table), "--var", "z", "--out", str(tmp_path)])
    assert bad.exit_code != 0
