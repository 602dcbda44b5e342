"""Cell problems for domain sweeps: fit a lobe model to the GGX lobe of one (roughness, cos_theta)
cell, or a curve to tabulated data. Both are picklable (plain configuration; everything heavy is
built inside ``fit_cell``) and follow the cell-problem contract: ``param_names`` and
``fit_cell(coords, hint, seed) -> CellResult``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import replace
from typing import Any

import numpy as np

from ..errors import (
    ApproxlabError,
    check_choice,
    check_directions,
    check_positive_int,
    check_range,
)
from ..references.ggx import GGX, alpha_from_roughness
from ..references.protocol import BoundLobe
from ..references.sampling import UniformSphere, vndf_directions, vndf_pdf
from ..sphere import view_direction
from .constraints import integral_constraint
from .objectives import NORMS, LobeObjective, PointSet, ResidualObjective, check_chi2_floor
from .optimizers import method_info, method_options
from .parameters import Parameters
from .result import CellResult
from .scaling import ScaledObjective, jacobian_scale, scale_constraint, scale_parameters
from .smoothing import Prior, penalize
from .starts import POLISHES, StartPlan, aim_guess, fit_from_starts

SCALINGS = ("jacobian", "none")


class GGXLobe:
    """The GGX lobe of one view as a reference: ``__call__(l)`` is f(v, l) and ``sample``/``pdf``
    are its VNDF sampler, bound to v = view_direction(mu).

    ``sample`` and ``pdf`` run the fused one-view kernels of ``references.sampling``
    (``vndf_directions``/``vndf_pdf``: the same directions bit for bit, pdf values within a few
    ulp of ``GGX.sample``/``GGX.pdf``); building a cell's point set is then a few ms, not ~5x that.
    """

    def __init__(self, roughness: float, mu: float, *, g2: str = "height-correlated") -> None:
        self.ggx = GGX(roughness, g2=g2)
        self.view = view_direction(mu)

    def __call__(self, dirs: np.ndarray) -> np.ndarray:
        return self.ggx.eval(self.view, dirs)

    def sample(self, u: np.ndarray) -> np.ndarray:
        u = np.asarray(u, dtype=np.float64)
        if u.ndim != 2 or u.shape[1] != 2 or not (np.all(u >= 0.0) and np.all(u < 1.0)):
            return self.ggx.sample(self.view, u)  # the checked path words the error
        return vndf_directions(self.view, float(self.ggx.alpha), u)

    def pdf(self, dirs: np.ndarray) -> np.ndarray:
        d = check_directions("dirs", dirs, owner="GGXLobe")
        if d.ndim != 2:
            return self.ggx.pdf(self.view, d)
        return vndf_pdf(self.view, d, float(self.ggx.alpha))


def check_coarse_samples(coarse: int, samples: int, mirror: bool, what: str) -> None:
    """The rule for a coarse subset's size (``coarse_samples``), one wording wherever it is
    given: 0 (off), or in [16, samples), and even where the point set is mirrored (the subset
    is a prefix of directions and their mirror images). ``what`` names it in the error."""
    even = coarse % 2 == 0 or not mirror
    if coarse and not (16 <= coarse < samples and even):
        parity = "an even integer" if mirror else "an integer"
        raise ApproxlabError(
            f"The {what} must be 0 (off) or {parity} in [16, samples = {samples})"
            f"{' (the point set is mirrored)' if mirror else ''}; got {coarse}."
        )


class LobeFitProblem:
    """Fit ``model`` to the GGX lobe of the cell {'roughness': r, 'cos_theta': mu}.

    The point set holds ``samples`` directions: a fraction ``1 - defensive`` drawn by VNDF from the
    lobe and ``defensive`` uniformly on the sphere, combined by the balance heuristic; the uniform
    part makes the pure-MC norms see the model where the lobe is 0 (below the horizon), which the
    closed-form L2 path does not need. The cell seed draws the point set, so a seeded sweep
    repeats bit for bit. ``albedo_constraint`` adds "the model's integral equals the lobe's albedo"
    (estimated on the point set); methods without native constraints eliminate ``solve_for``
    (affine: an amplitude). The reported error is the relative L2 error sqrt(int (f-g)^2 / int f^2).

    ``scaling="jacobian"`` (default) optimizes z = x / s with the Gauss-Newton scale s of the
    model at the cell's guess (see fitting.scaling; its one model Jacobian counts in nfev); the
    table still holds x. It needs the model's ``eval_grad``; without one, or with "none", the
    optimizer sees x itself.

    ``mirror=True`` (default) draws the point set as N / 2 directions per strategy plus their
    mirror images y -> -y (``PointSet.importance(mirror=True)``): the view lies in the xz plane,
    so the lobe, the VNDF pdf and the uniform pdf are all even in y and the set is an exactly
    symmetric antithetic one of the same size (the uniform count is rounded to an even number;
    ``samples`` must be even). Plane-symmetric models (``model.plane_symmetric``) are then fitted
    on the folded half (see ``LobeObjective``): the same objective at half the model evaluations.

    ``coarse_samples=n`` (0: off) refines every start (guess, scan, continuation) on the first n
    points of the cell's point set (the same seed: :meth:`PointSet.prefix`), values each coarse
    minimum on the full set and polishes only the lowest there (``starts.fit_from_starts(
    coarse=...)``): the starts cost most of a cell's evaluations and usually end in one basin,
    so the full set runs one local fit per cell instead of one per start. The Jacobian scale is
    computed on the subset too. The objective (norm, relative scale) is the full set's; the
    reported error too. ``polish``: "frame" (default) polishes in the coarse objective's Newton
    frame, "plain" in the scaled coordinates (``starts.fit_from_starts``, fitting/polish.py).

    ``reference``: None (default) fits the GGX lobe above; otherwise a spec with ``at(roughness)
    -> reference`` and ``config`` (fitting.reference_spec.ReferenceSpec): the point set is drawn
    from that reference's sampler (or the cosine, references.protocol.BoundLobe) plus the
    defensive uniform part, and the guess's alpha is the reference's context alpha. Mirroring
    assumes the reference is even in y for a view in the xz-plane (isotropic BRDFs are).
    """

    def __init__(
        self,
        model: Any,
        *,
        samples: int = 4096,
        defensive: float = 0.1,
        norm: str = "l2",
        closed_form: bool | None = None,
        resample_model: int = 0,
        method: str = "lbfgsb",
        options: Mapping[str, Any] | None = None,
        starts: StartPlan | None = None,
        max_nfev: int | None = None,
        g2: str = "height-correlated",
        albedo_constraint: bool = False,
        solve_for: str | None = None,
        scaling: str = "jacobian",
        mirror: bool = True,
        coarse_samples: int = 0,
        polish: str = "frame",
        reference: Any = None,
        chi2_floor: float | None = None,
    ) -> None:
        self.model = model
        self.reference = reference
        self.param_names = tuple(model.param_names)
        self.samples = check_positive_int("samples", samples, owner="LobeFitProblem", minimum=16)
        self.defensive = float(check_range("defensive", defensive, 0.0, 1.0, high_open=True))
        self.norm = check_choice("norm", norm, NORMS, owner="LobeFitProblem")
        self.chi2_floor = check_chi2_floor(self.norm, chi2_floor)
        self.closed_form = closed_form
        self.resample_model = check_positive_int(
            "resample_model", resample_model, owner="LobeFitProblem", minimum=0
        )
        self.method = method_info(method).name
        method_options(self.method, options)  # unknown options fail here, not in a worker
        self.options = dict(options or {})
        self.starts = starts or StartPlan()
        self.max_nfev = max_nfev
        self.g2 = check_choice("g2", g2, ("height-correlated", "separable"), owner="LobeFitProblem")
        self.albedo_constraint = bool(albedo_constraint)
        self.solve_for = solve_for
        self.scaling = check_choice("scaling", scaling, SCALINGS, owner="LobeFitProblem")
        if not isinstance(mirror, bool):
            raise ApproxlabError(
                f"The 'mirror' parameter of LobeFitProblem must be True or False; got {mirror!r}."
            )
        if mirror and self.samples % 2:
            raise ApproxlabError(
                f"The 'samples' parameter of LobeFitProblem must be even with mirror=True "
                f"(half the directions and their mirror images); got {self.samples}."
            )
        self.mirror = mirror
        self.coarse_samples = check_positive_int(
            "coarse_samples", coarse_samples, owner="LobeFitProblem", minimum=0
        )
        check_coarse_samples(
            self.coarse_samples,
            self.samples,
            mirror,
            "'coarse_samples' parameter of LobeFitProblem",
        )
        self.polish = check_choice("polish", polish, POLISHES, owner="LobeFitProblem")

    #: A smoothing pass (fitting/smoothing.py) may hand :meth:`fit_cell` a Prior as its hint.
    accepts_prior = True

    @property
    def lut_layout(self) -> Any:
        """The model's LUT encoding (models/lut.py), in which smoothing measures curvature;
        None for a model the registry does not know."""
        from ..models import registry

        try:
            return registry.entry_of(self.model).lut
        except ApproxlabError:
            return None

    @property
    def config(self) -> dict[str, Any]:
        """What decides the numbers (for the sweep's config hash)."""
        return {
            "problem": "lobe-fit",
            "model": type(self.model).__qualname__,
            "model_config": getattr(self.model, "config", None),
            "param_names": list(self.param_names),
            "samples": self.samples,
            "defensive": self.defensive,
            "norm": self.norm,
            "closed_form": self.closed_form,
            "resample_model": self.resample_model,
            "method": self.method,
            "options": self.options,
            "starts": self.starts.to_dict(),
            "max_nfev": self.max_nfev,
            "g2": self.g2,
            "albedo_constraint": self.albedo_constraint,
            "solve_for": self.solve_for,
            "scaling": self.scaling,
            "mirror": self.mirror,
            "coarse_samples": self.coarse_samples,
            "polish": self.polish,
            # only when given: a GGX problem's config (and the sweep's hash) stays as it was
            **({} if self.reference is None else {"reference": self.reference.config}),
            **({} if self.chi2_floor is None else {"chi2_floor": self.chi2_floor}),
        }

    def _cell(self, coords: Mapping[str, float]) -> tuple[float, float]:
        missing = {"roughness", "cos_theta"} - set(coords)
        if missing:
            raise ApproxlabError(
                f"The 'coords' of LobeFitProblem need 'roughness' and 'cos_theta'; "
                f"missing {sorted(missing)}."
            )
        return float(coords["roughness"]), float(coords["cos_theta"])

    def point_set(
        self, coords: Mapping[str, float], seed: int, *, samples: int | None = None
    ) -> PointSet:
        """The cell's fixed point set (VNDF + defensive uniform sphere, balance heuristic),
        y-mirrored unless ``mirror`` is False; ``samples`` (default: the problem's) sizes it.

        A smaller ``samples`` with the same seed is a subset of the full set: each strategy's
        scrambled Sobol points are a prefix of the same sequence (``sphere.sobol_points``), with
        the balance weights of the smaller counts."""
        roughness, mu = self._cell(coords)
        if self.reference is None:
            lobe = GGXLobe(roughness, mu, g2=self.g2)
        else:
            lobe = BoundLobe(self.reference.at(roughness), view_direction(mu))
        counts = self.strategy_counts(samples)
        strategies = list(zip([lobe, UniformSphere()][: len(counts)], counts, strict=True))
        return PointSet.importance(lobe, strategies, seed=seed, mirror=self.mirror)

    def strategy_counts(self, samples: int | None = None) -> list[int]:
        """Points per strategy of a ``samples``-point set: [VNDF] or [VNDF, uniform]."""
        samples = self.samples if samples is None else samples
        n_uniform = self.uniform_count(samples)
        return [samples - n_uniform] + ([n_uniform] if n_uniform else [])

    def uniform_count(self, samples: int | None = None) -> int:
        """The defensive uniform directions of a ``samples``-point set: samples x defensive,
        rounded to an even count when mirroring (both strategies are then split into halves)."""
        samples = self.samples if samples is None else samples
        if self.mirror:
            return 2 * round(samples * self.defensive / 2)
        return round(samples * self.defensive)

    def cell_model(self, albedo: float) -> Any:
        """The model for one cell: equal-energy models carry their cell's albedo (the point
        set's estimate of E(mu, alpha), the same estimator the objective integrates with)."""
        if getattr(self.model, "amplitude", None) == "equal-energy" and hasattr(
            self.model, "with_albedo"
        ):
            return self.model.with_albedo(albedo)
        return self.model

    def objective(
        self,
        coords: Mapping[str, float],
        seed: int,
        *,
        model=None,
        points: PointSet | None = None,
    ) -> LobeObjective:
        """The cell's objective on its point set (``points``: another set, e.g. a
        :meth:`PointSet.prefix` of it; ``model``: the cell model to use, default bound to the
        set's albedo)."""
        if points is None:
            points = self.point_set(coords, seed)
        return LobeObjective(
            self.cell_model(points.f1) if model is None else model,
            points,
            norm=self.norm,
            closed_form=self.closed_form,
            resample_model=self.resample_model,
            chi2_floor=self.chi2_floor,
        )

    def fit_cell(self, coords: dict[str, float], hint: np.ndarray | None, seed: int) -> CellResult:
        roughness, mu = self._cell(coords)
        objective = self.objective(coords, seed)
        albedo = objective.points.f1
        model = objective.model
        context = {"view": view_direction(mu), "alpha": float(alpha_from_roughness(roughness))}
        lobe = None
        if self.reference is not None:  # the target lobe's own width (references.protocol)
            lobe = self.reference.at(roughness).context(view_direction(mu))
            context["alpha"] = lobe.alpha
        if albedo > 0:
            context["albedo"] = albedo
        guess = np.asarray(model.guess(**context), dtype=np.float64)
        bounds = model.default_bounds(**context)
        if lobe is not None:  # about the lobe's mean direction, not GGX's mirror direction
            guess = aim_guess(self.param_names, guess, lobe.view, lobe.axis, bounds)
        parameters = Parameters.from_values(self.param_names, guess, bounds)
        constraints = ()
        if self.albedo_constraint:
            constraints = (
                integral_constraint(model, albedo, solve_for=self.solve_for, affine=True),
            )
        rough = None
        if self.coarse_samples:  # the same cell model (albedo of the full set), fewer points
            subset = objective.points.prefix(self.strategy_counts(self.coarse_samples))
            rough = self.objective(coords, seed, model=model, points=subset)
        scale, spent = np.ones(guess.size), 0
        if self.scaling == "jacobian" and hasattr(model, "eval_grad"):
            # On the coarse subset where there is one: a preconditioner needs the columns'
            # magnitudes, not their last digits, and the model Jacobian on all 32768 directions
            # cost ~4 ms of a ~40 ms cell (Combined(4)). The folded half where the objective
            # folds (LobeObjective), else the point set.
            source = objective if rough is None else rough
            points = source.points
            dirs, _, weights = getattr(
                source, "quadrature_points", (points.dirs, points.f, points.weights)
            )
            scale = jacobian_scale(model, guess, dirs, weights, bounds)
            spent = 1  # the model Jacobian at the guess
        lower, upper = (np.array(b, dtype=np.float64) for b in zip(*bounds, strict=True))
        scaled = ScaledObjective(objective, scale, lower, upper)
        coarse = None if rough is None else ScaledObjective(rough, scale, lower, upper)
        internal = scale_parameters(parameters, scale)
        if isinstance(hint, Prior):  # a smoothing pass (fitting/smoothing.py)
            scaled, coarse, starts = penalize(hint, scale, scaled, coarse)
            scanned = 0
        else:
            starts, scanned = self.starts.starts(
                scaled,
                internal,
                guess=guess / scale,
                hint=None if hint is None else np.asarray(hint, dtype=np.float64) / scale,
                seed=seed,
            )
        best, results = fit_from_starts(
            scaled,
            internal,
            starts,
            self.method,
            options=self.options,
            seed=seed,
            max_nfev=self.max_nfev,
            constraints=tuple(scale_constraint(c, scale) for c in constraints),
            extra_nfev=spent + scanned,
            coarse=coarse,
            polish=self.polish,
        )
        best = replace(best, x=scaled.x(best.x))
        return CellResult.from_fit(
            best, objective.relative_l2(best.x), starts=tuple(r.start for r in results)
        )


class CurveFitProblem:
    """Fit ``fn(xdata, params)`` to tabulated ``ydata`` for each cell, where ``data(coords, seed)
    -> (xdata, ydata, weights or None)`` produces the cell's data (a picklable callable) and
    ``guess(coords) -> params`` the start. The reported error is the relative RMS residual
    |r| / |w y|."""

    def __init__(
        self,
        fn: Callable[[np.ndarray, np.ndarray], np.ndarray],
        param_names: tuple[str, ...],
        data: Callable[[Mapping[str, float], int], tuple[np.ndarray, np.ndarray, Any]],
        guess: Callable[[Mapping[str, float]], np.ndarray],
        *,
        bounds: list[tuple[float, float]] | None = None,
        jac: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
        method: str = "trf",
        options: Mapping[str, Any] | None = None,
        starts: StartPlan | None = None,
        max_nfev: int | None = None,
    ) -> None:
        self.fn, self.param_names, self.data, self.guess = fn, tuple(param_names), data, guess
        self.bounds, self.jac = bounds, jac
        self.method = method_info(method).name
        method_options(self.method, options)  # unknown options fail here, not in a worker
        self.options = dict(options or {})
        self.starts = starts or StartPlan()
        self.max_nfev = max_nfev

    @property
    def config(self) -> dict[str, Any]:
        return {
            "problem": "curve-fit",
            "fn": getattr(self.fn, "__qualname__", repr(self.fn)),
            "param_names": list(self.param_names),
            "bounds": self.bounds,
            "method": self.method,
            "options": self.options,
            "starts": self.starts.to_dict(),
            "max_nfev": self.max_nfev,
        }

    def fit_cell(self, coords: dict[str, float], hint: np.ndarray | None, seed: int) -> CellResult:
        xdata, ydata, weights = self.data(coords, seed)
        objective = ResidualObjective(self.fn, xdata, ydata, weights=weights, jac=self.jac)
        guess = np.asarray(self.guess(coords), dtype=np.float64)
        parameters = Parameters.from_values(self.param_names, guess, self.bounds)
        starts, spent = self.starts.starts(objective, parameters, guess=guess, hint=hint, seed=seed)
        best, results = fit_from_starts(
            objective,
            parameters,
            starts,
            self.method,
            options=self.options,
            seed=seed,
            max_nfev=self.max_nfev,
            extra_nfev=spent,
        )
        scale = float(np.linalg.norm(objective.weights * objective.ydata))
        error = float(np.sqrt(best.fun)) / scale if scale > 0 else float(np.sqrt(best.fun))
        return CellResult.from_fit(best, error, starts=tuple(r.start for r in results))
