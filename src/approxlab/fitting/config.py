"""The TOML configuration of ``approxlab fit``: schema, validation and the problem it builds.

A config has a top-level ``seed`` and the sections below (defaults in brackets). Every key is
checked: unknown keys, values of the wrong type or out of range and missing required keys raise
:class:`ApproxlabError` naming the key (the CLI prints it on one line and exits with code 2).

    seed = 0                          # [0] integer >= 0; every cell's seed derives from it

    [domain.roughness]                # one sub-table per axis, in table order (>= 1 axis)
    size = 16                         # required, integer >= 1
    low = 0.0                         # [0.0]   high = 1.0 [1.0]
    mapping = "linear"                # [linear] see approxlab.domain.MAPPINGS
    sampling = "centre"               # [centre] or "node"

    [reference]                       # the function to approximate: the GGX lobe, F = 1
    kind = "ggx"                      # [ggx]
    g2 = "height-correlated"          # [height-correlated] or "separable"

    [model]
    name = "combined"                 # required: sg, asg, multi-lobe, combined, hybrid or
                                      # another name of the model registry
    lobes = 4                         # further keys: that model's constructor's keywords
    amplitude = "free"                # (here CombinedMultiLobe's)

    [objective]                       # see fitting.problem.LobeFitProblem
    norm = "l2"                       # [l2] l1, l2, l3, relative-l2, relative-chi2
    chi2_floor = 0.01                 # [0.01] relative-chi2 only: its floor, a fraction of
                                      # the cell's largest lobe value, in (0, 1]
    samples = 32768                   # [32768] points per cell, integer in [16, 2^24]
    defensive = 0.1                   # [0.1] share of uniform-sphere points (rest: VNDF), [0, 1)
    closed_form = true                # [absent: automatic] closed-form int g^2 for L2 norms
    resample_model = 0                # [0] MIS points re-drawn from the model at each x
    albedo_constraint = false         # [false] the model's integral equals the lobe's albedo
    solve_for = "amplitude"           # [absent] parameter eliminated by that constraint
    coarse_samples = 2048             # [absent: off] refine every start on this many of the
                                      # points first, polish the lowest on all (0, or even
                                      # in [16, samples))

    [optimizer]
    method = "nelder-mead"            # [lbfgsb] a registered method (fitting.optimizers)
    options = { maxiter = 2000 }      # [{}] the method's own options (unknown ones are errors)
    max_nfev = 20000                  # [absent: unlimited] evaluation budget per start
    scaling = "jacobian"              # [jacobian] Gauss-Newton diagonal scaling, or "none"
    polish = "frame"                  # [frame] with coarse_samples: polish in the coarse
                                      # Newton frame (gradient methods), or "plain"

    [starts]
    guess = true                      # [true] the model's guess
    scan = 0                          # [0] keep this many of a seeded scan ...
    scan_candidates = 64              # [64] ... of this many candidates
    continuation = "cos_theta"        # [absent] continue along this axis ...
    direction = "descending"          # [ascending] ... in this direction

    [smoothing]                       # [absent: off] after the sweep, refit every cell with a
    passes = 4                        # [4] penalty on the second differences of the
    weight = 3e-2                     # [3e-2] parameters between neighbouring cells
                                      # (fitting/smoothing.py; weight in (0, 1e6])

:func:`load_config` returns the validated config with every default filled in: that complete
dict is what the table and the run store record, so two configs that mean the same hash the same.
The other [reference] kinds (beckmann, charlie, merl, python) and their keys are those of
:mod:`approxlab.fitting.reference_spec`; without [reference] a config is what it always was.
"""

from __future__ import annotations

import inspect
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from ..domain import MAPPINGS, SAMPLINGS, Axis, Domain
from ..errors import ApproxlabError, check_choice, check_range
from ..models import registry
from .config_schema import (
    REQUIRED,
    Key,
    as_table,
    bool_key,
    check_section,
    choice_key,
    int_key,
    number_key,
    string_key,
)
from .objectives import NORMS
from .optimizers import method_info, method_names
from .problem import SCALINGS, LobeFitProblem, check_coarse_samples
from .smoothing import DEFAULT_PASSES, DEFAULT_WEIGHT, Smoothing
from .starts import POLISHES, StartPlan
from .sweep import DIRECTIONS

#: Constructor keywords that are per-cell values, not settings.
_MODEL_CELL_KEYWORDS = ("albedo",)
SAMPLES_MAX = 1 << 24


AXIS_SCHEMA = {
    "size": Key(REQUIRED, int_key(1)),
    "low": Key(0.0, number_key(-1e300, 1e300)),
    "high": Key(1.0, number_key(-1e300, 1e300)),
    "mapping": Key("linear", choice_key(MAPPINGS)),
    "sampling": Key("centre", choice_key(SAMPLINGS)),
}
OBJECTIVE_SCHEMA = {
    "norm": Key("l2", choice_key(NORMS)),
    "samples": Key(32768, int_key(16, SAMPLES_MAX)),
    "defensive": Key(0.1, number_key(0.0, 0.999)),
    "closed_form": Key(None, bool_key),
    "resample_model": Key(0, int_key(0, SAMPLES_MAX)),
    "albedo_constraint": Key(False, bool_key),
    "solve_for": Key(None, string_key),
    "coarse_samples": Key(None, int_key(0, SAMPLES_MAX)),
    "chi2_floor": Key(None, number_key(1e-12, 1.0)),
}
OPTIMIZER_SCHEMA = {
    "method": Key("lbfgsb", lambda name, value: check_choice(name, value, method_names())),
    "options": Key({}, as_table),
    "max_nfev": Key(None, int_key(1)),
    "scaling": Key("jacobian", choice_key(SCALINGS)),
    "polish": Key(None, choice_key(POLISHES)),
}


def _starts_schema(axes: list[str]) -> dict[str, Key]:
    return {
        "guess": Key(True, bool_key),
        "scan": Key(0, int_key(0)),
        "scan_candidates": Key(64, int_key(1)),
        "continuation": Key(None, choice_key(tuple(axes))),
        "direction": Key("ascending", choice_key(DIRECTIONS)),
    }


SMOOTHING_SCHEMA = {
    "passes": Key(DEFAULT_PASSES, int_key(1, 100)),
    "weight": Key(DEFAULT_WEIGHT, number_key(1e-12, 1e6)),
}

TOP_SCHEMA = (
    "seed", "domain", "reference", "model", "objective", "optimizer", "starts", "smoothing",
)  # fmt: skip

#: Axes a lobe fit understands, and the range of each one's values.
AXIS_RANGES = {"roughness": (0.0, 1.0), "cos_theta": (0.0, 1.0)}


def _check_domain(data: Any) -> dict[str, Any]:
    data = as_table("domain", data)
    if not data:
        raise ApproxlabError(
            "The [domain] section needs at least one axis, e.g. [domain.roughness]."
        )
    out = {}
    for name in AXIS_RANGES:
        if name not in data:
            raise ApproxlabError(f"Missing required key {name!r} in [domain] (a lobe fit's axes).")
    for name, axis in data.items():
        if name not in AXIS_RANGES:
            allowed = ", ".join(repr(k) for k in AXIS_RANGES)
            raise ApproxlabError(f"Unknown key {name!r} in [domain]; allowed are {allowed}.")
        spec = check_section(f"domain.{name}", axis, AXIS_SCHEMA)
        low, high = AXIS_RANGES[name]
        check_range(f"domain.{name}.low", spec["low"], low, high)
        check_range(f"domain.{name}.high", spec["high"], low, high)
        if not spec["low"] < spec["high"]:
            raise ApproxlabError(
                f"The 'domain.{name}.low' parameter must be below 'domain.{name}.high'; "
                f"got low={spec['low']:g}, high={spec['high']:g}."
            )
        Axis(name, **spec)  # the domain's own checks (e.g. node sampling needs size >= 2)
        out[name] = spec
    return out


def _model_defaults(factory: Callable[..., Any]) -> dict[str, Any]:
    """The settings of a model: its factory's keywords (minus per-cell values) and defaults."""
    params = inspect.signature(factory).parameters.values()
    return {
        p.name: p.default
        for p in params
        if p.name not in _MODEL_CELL_KEYWORDS and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)
    }


def _check_model(data: Any) -> dict[str, Any]:
    data = as_table("model", data)
    if "name" not in data:
        raise ApproxlabError("Missing required key 'name' in [model].")
    # the models a config can name: the registry's (models/registry.py), with their factories'
    # keywords as the [model] settings
    name = check_choice("model.name", data["name"], registry.names())
    defaults = _model_defaults(registry.entry(name).factory)
    for key in data:
        if key != "name" and key not in defaults:
            allowed = ", ".join(repr(k) for k in ("name", *defaults))
            raise ApproxlabError(
                f"Unknown key {key!r} in [model] for model '{name}'; allowed are {allowed}."
            )
    settings = {**defaults, **{k: v for k, v in data.items() if k != "name"}}
    # The model's own checks, now, not in a worker. Equal-energy combined models are fine: the
    # lobe fit binds each cell's albedo (LobeFitProblem.cell_model -> model.with_albedo(E)).
    make_model({"name": name, **settings})
    return {"name": name, **settings}


def make_model(section: Mapping[str, Any]) -> Any:
    """The model of a validated [model] section (models/registry.py ``make_model``)."""
    try:
        return registry.make_model(section)
    except ApproxlabError as exc:
        raise ApproxlabError(f"In [model]: {exc}") from None


def _check_optimizer(data: Any) -> dict[str, Any]:
    out = check_section("optimizer", data, OPTIMIZER_SCHEMA)
    allowed = method_info(out["method"]).defaults
    for key in out["options"]:
        if key not in allowed:
            names = ", ".join(repr(k) for k in allowed) or "none"
            raise ApproxlabError(
                f"Unknown key {key!r} in [optimizer.options] for method '{out['method']}'; "
                f"allowed are {names}."
            )
    return out


def _check_starts(data: Any, axes: list[str]) -> dict[str, Any]:
    out = check_section("starts", data, _starts_schema(axes))
    if out["scan"] > out["scan_candidates"]:
        raise ApproxlabError(
            "The 'starts.scan' parameter must be <= 'starts.scan_candidates' "
            f"({out['scan_candidates']}); got {out['scan']}."
        )
    if not out["guess"] and not out["scan"]:
        raise ApproxlabError(
            "The [starts] section gives no cold start: set 'starts.guess' = true or 'starts.scan' "
            ">= 1."
        )
    return out


def _check_objective(data: Any) -> dict[str, Any]:
    out = check_section("objective", data, OBJECTIVE_SCHEMA)
    # Checked here, at load time, so that the error names the key; configs fit mirrored sets.
    check_coarse_samples(
        out.get("coarse_samples", 0), out["samples"], True, "'objective.coarse_samples' parameter"
    )
    return out


def validate_config(raw: Mapping[str, Any]) -> dict[str, Any]:
    """The validated config with defaults filled in (see the module docstring for the schema)."""
    raw = as_table("config", raw)
    unknown = [k for k in raw if k not in TOP_SCHEMA]
    if unknown:
        allowed = ", ".join(repr(k) for k in TOP_SCHEMA)
        raise ApproxlabError(
            f"Unknown key {unknown[0]!r} at the top level of the config; allowed are {allowed}."
        )
    for key in ("domain", "model"):
        if key not in raw:
            raise ApproxlabError(f"Missing required section [{key}] in the config.")
    domain = _check_domain(raw["domain"])
    return {
        "seed": int_key(0)("seed", raw.get("seed", 0)),
        "domain": domain,
        "reference": _check_reference(raw.get("reference", {})),
        "model": _check_model(raw["model"]),
        "objective": _check_objective(raw.get("objective", {})),
        "optimizer": _check_optimizer(raw.get("optimizer", {})),
        "starts": _check_starts(raw.get("starts", {}), list(domain)),
        # only when given: a config without smoothing validates (and hashes) as it always did
        **(
            {"smoothing": check_section("smoothing", raw["smoothing"], SMOOTHING_SCHEMA)}
            if "smoothing" in raw
            else {}
        ),
    }


def _check_reference(data: Any) -> dict[str, Any]:
    from .reference_spec import check_reference  # (it reads this module's Key and checks)

    return check_reference(data)


def _make_reference(section: Mapping[str, Any]) -> Any:
    from .reference_spec import make_reference

    return make_reference(section)


def load_config(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read and validate a TOML config file."""
    from ..tomlfile import read_toml

    return validate_config(read_toml(path))


def domain_of(config: Mapping[str, Any]) -> Domain:
    """The Domain of a validated config (axes in table order)."""
    return Domain([Axis(name, **spec) for name, spec in config["domain"].items()])


#: The sections that describe the problem (the sweep adds the domain, seed and continuation).
PROBLEM_SECTIONS = ("reference", "model", "objective", "optimizer", "starts")


@dataclass(frozen=True)
class FitJob:
    """What a validated config asks the sweep to do."""

    problem: LobeFitProblem
    domain: Domain
    seed: int
    continuation: str | None
    direction: str
    config: dict[str, Any]
    smoothing: Smoothing | None = None

    @property
    def problem_config(self) -> dict[str, Any]:
        return {k: self.config[k] for k in PROBLEM_SECTIONS}

    def run(
        self,
        executor: Any,
        *,
        checkpoint: str | os.PathLike[str] | None = None,
        resume: bool = False,
        progress: Callable[[int, int], None] | None = None,
    ) -> Any:
        """Sweep this job's problem over its domain (fitting.sweep.sweep) -> the FitTable."""
        from .sweep import sweep

        return sweep(
            self.problem,
            self.domain,
            seed=self.seed,
            executor=executor,
            continuation=self.continuation,
            direction=self.direction,
            checkpoint=checkpoint,
            resume=resume,
            progress=progress,
            config=self.problem_config,
            smoothing=self.smoothing,
        )


def build_job(config: Mapping[str, Any]) -> FitJob:
    """The sweep of a config validated by :func:`validate_config`: a :class:`LobeFitProblem`
    fitting the [model] to the GGX lobe of each (roughness, cos_theta) cell."""
    objective, optimizer, starts = config["objective"], config["optimizer"], config["starts"]
    problem = LobeFitProblem(
        make_model(config["model"]),
        samples=objective["samples"],
        defensive=objective["defensive"],
        norm=objective["norm"],
        chi2_floor=objective.get("chi2_floor"),
        closed_form=objective.get("closed_form"),
        resample_model=objective["resample_model"],
        method=optimizer["method"],
        options=optimizer["options"],
        starts=StartPlan(
            guess=starts["guess"],
            scan=starts["scan"],
            scan_candidates=starts["scan_candidates"],
            continuation=starts.get("continuation") is not None,
        ),
        max_nfev=optimizer.get("max_nfev"),
        g2=config["reference"].get("g2", "height-correlated"),
        reference=_make_reference(config["reference"]),
        albedo_constraint=objective["albedo_constraint"],
        solve_for=objective.get("solve_for"),
        scaling=optimizer["scaling"],
        coarse_samples=objective.get("coarse_samples", 0),
        polish=optimizer.get("polish", "frame"),
    )
    return FitJob(
        problem=problem,
        domain=domain_of(config),
        seed=config["seed"],
        continuation=starts.get("continuation"),
        direction=starts["direction"],
        config=dict(config),
        smoothing=Smoothing(**config["smoothing"]) if "smoothing" in config else None,
    )
