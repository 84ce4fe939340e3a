"""The studies behind `rig simulate`: modal data, regime maps, transmissibility and damage error.

Each study takes a `sim.model_config.Model` and returns a frozen dataclass; `rig.studies.outputs`
turns
results into JSON, CSV and text, `rig.studies.plots` into figures. Everything is in the paper's
non-dimensional groups: frequency ratio rho = omega / sqrt(k/m), friction ratio beta = F0 / Q0,
transmissibility in x k / Q0 (phase relative to the force), DOF indices 0-based (the CLI and the
JSON files are 1-based).

Frequency grids (`rig.studies.grids`): the default band and START:STOP:N spans.

Non-converged steady states keep their flag and residual in every result; they are left out of the
error integrals (`analysis.error`, `where=`) and counted in the summaries.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from analysis.error import Difference, error, normalized_error
from rig.studies.grids import (
    Grid,
    Span,
    StudyInputError,
    beta_values,
    default_rho_stop,
    dof_index,
    rho_values,
    stuck_or_none,
)
from sim import linear
from sim.model import Chain
from sim.model_config import Model
from sim.schema.executor import Executor
from sim.sweep import Sweep, sweep

__all__ = [
    "DEFAULT_DAMAGE_BETAS",
    "DEFAULT_TRANSMISSIBILITY_BETAS",
    "Curve",
    "DamageCase",
    "DamageStudy",
    "ModalStudy",
    "ModalSystem",
    "RegimeStudy",
    "TransmissibilityStudy",
    "damage_study",
    "modal_study",
    "regime_study",
    "transmissibility_study",
]

DEFAULT_REGIME_POINTS = (120, 40)  # rho, beta
DEFAULT_TRANSMISSIBILITY_BETAS = (0.25, 0.5, 1.0, 2.0, 4.0)  # Fig. 3
DEFAULT_DAMAGE_BETAS = (0.1, 1.0, 10.0)  # Sec. 3.3
OVERLAY_BETAS = 200


def _damaged(model: Model) -> Chain:
    if model.damaged is None:
        raise StudyInputError(f"damage: expected a model with a damage scenario, got none in "
                              f"model {model.name!r}")
    return model.damaged


# ----- modal -----------------------------------------------------------------------------------

@dataclass(frozen=True)
class ModalSystem:
    """Modes of one chain: frictionless (all DOFs) and fully stuck (None without a stuck system).

    Frequencies relative to sqrt(k/m) as in Table B.1; shapes (n_dof, n_modes) mass-normalized."""

    labels: tuple[str, ...]
    frictionless: linear.Modes
    stuck_labels: tuple[str, ...]
    fully_stuck: linear.Modes | None


@dataclass(frozen=True)
class ModalStudy:
    """Table B.1: the safe system and, where the model has one, the damaged system."""

    model: str
    safe: ModalSystem
    damaged: ModalSystem | None


def _modal_system(chain: Chain) -> ModalSystem:
    stuck = stuck_or_none(chain)
    return ModalSystem(chain.labels, linear.modes(chain), stuck.labels if stuck else (),
                       linear.modes(stuck) if stuck else None)


def modal_study(model: Model) -> ModalStudy:
    """Natural frequencies, damping ratios and mode shapes (Table B.1, B.2, Appendix B)."""
    return ModalStudy(model.name, _modal_system(model.safe),
                      _modal_system(model.damaged) if model.damaged is not None else None)


# ----- regimes ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class RegimeStudy:
    """Fig. 2(b): the regime of the exact steady state on the grid beta x rho.

    `regime`, `converged`, `residual`, `stuck_fraction`, `stops_per_cycle`: (len(beta), len(rho))
    from `sim.sweep` (`sim.steady`);
    `linear_stuck`: where the linear criterion allows the fully-stuck state (|H| <= mu beta);
    `overlay`: the linear regime map on a fine log beta grid (breakaway curves, beta_lim);
    `paper_beta_lim`, `paper_breakaway` (per beta): Eqs. (14)-(16) corrected, only for the paper's
    configuration-1 2-DOF system (contact on x1, force on x2, stuck system m = k = 1), else None.
    """

    model: str
    rho: NDArray[np.float64]
    beta: NDArray[np.float64]
    regime: NDArray[np.str_]
    converged: NDArray[np.bool_]
    residual: NDArray[np.float64]
    stuck_fraction: NDArray[np.float64]
    stops_per_cycle: NDArray[np.int_]
    linear_stuck: NDArray[np.bool_]
    breakaway: list[NDArray[np.float64]]
    beta_lim: float
    overlay: linear.RegimeMap
    paper_beta_lim: float | None
    paper_breakaway: list[tuple[float, float]] | None

    @property
    def non_converged(self) -> int:
        """Number of grid points whose steady state did not converge."""
        return int(np.count_nonzero(~self.converged))

    @property
    def agreement(self) -> float:
        """Fraction of converged points where the exact regime is "stuck" iff `linear_stuck`."""
        same = (self.regime == "stuck") == self.linear_stuck
        return float(np.count_nonzero(same & self.converged) / max(1, np.count_nonzero(
            self.converged)))


def _paper_xi_star(chain: Chain) -> float | None:
    """xi* of Eq. (11) when `chain` is the paper's configuration 1 with a unit stuck mode."""
    stuck = stuck_or_none(chain)
    if chain.n != 2 or chain.contact != 0 or stuck is None:
        return None
    if not (np.isclose(stuck.mass[0, 0], 1.0) and np.isclose(stuck.stiffness[0, 0], 1.0)):
        return None
    return float(stuck.damping[0, 0] / 2.0)


def regime_study(model: Model, rho: Grid = None, beta: Grid = None, *,
                 refine: bool = False, executor: Executor | None = None) -> RegimeStudy:
    """Regimes of the safe chain on rho x beta (default: `DEFAULT_REGIME_POINTS`, rho uniform
    from rho_f / n to rho_f of the default band, beta geometric from 0.05 to 1.5 beta_lim)."""
    chain = model.safe
    n_rho, n_beta = DEFAULT_REGIME_POINTS
    if rho is None:  # a uniform map: n_rho steps of rho_f / n_rho (the lowest rho are costly)
        stop = default_rho_stop([chain])
        rho = Span(stop / n_rho, stop, n_rho)
    rho_grid = rho_values(rho, [chain], refine=refine)
    if beta is None:
        limit = linear.beta_lim(chain)
        beta = Span(0.05, 1.5 * limit if math.isfinite(limit) else 100.0, n_beta)
    betas = beta_values(beta, ())
    sw = sweep(chain, rho_grid, betas, executor=executor)
    linear_map = linear.regime_map(chain, rho_grid, betas)
    overlay = linear.regime_map(chain, rho_grid, np.geomspace(
        max(float(betas.min()), 1e-3), float(betas.max()), OVERLAY_BETAS))
    xi = _paper_xi_star(chain)
    return RegimeStudy(
        model.name, rho_grid, betas, np.asarray(sw.regime), np.asarray(sw.converged),
        np.asarray(sw.residual), np.asarray(sw.stuck_fraction), np.asarray(sw.stops_per_cycle),
        linear_map.stuck,
        linear_map.breakaway, linear_map.beta_lim, overlay,
        linear.paper_beta_lim(xi) if xi is not None else None,
        [linear.paper_breakaway(xi, b) if b > 0 else (math.nan, math.nan) for b in betas]
        if xi is not None else None)


# ----- transmissibility ------------------------------------------------------------------------

@dataclass(frozen=True)
class Curve:
    """The steady-state first harmonic of one DOF along rho at one beta (Eq. 17), x k / Q0."""

    beta: float
    harmonic: NDArray[np.complex128]
    regime: NDArray[np.str_]
    converged: NDArray[np.bool_]
    residual: NDArray[np.float64]
    stuck_fraction: NDArray[np.float64]
    stops_per_cycle: NDArray[np.int_]

    @property
    def non_converged(self) -> int:
        """Number of points whose steady state did not converge."""
        return int(np.count_nonzero(~self.converged))


def _curves(sw: Sweep, dof: int) -> tuple[Curve, ...]:
    return tuple(Curve(float(b), np.asarray(sw.harmonic[i, :, dof]), np.asarray(sw.regime[i]),
                       np.asarray(sw.converged[i]), np.asarray(sw.residual[i]),
                       np.asarray(sw.stuck_fraction[i]), np.asarray(sw.stops_per_cycle[i]))
                 for i, b in enumerate(sw.beta))


@dataclass(frozen=True)
class TransmissibilityStudy:
    """Fig. 3: transmissibility of DOF `dof` (0-based, label `label`) per beta, with the
    frictionless and the fully-stuck ones (None when there is no stuck system; the contact DOF
    itself is 0 when stuck)."""

    model: str
    system: str
    dof: int
    label: str
    rho: NDArray[np.float64]
    curves: tuple[Curve, ...]
    frictionless: NDArray[np.complex128]
    fully_stuck: NDArray[np.complex128] | None

    @property
    def non_converged(self) -> int:
        """Non-converged points over all curves."""
        return sum(c.non_converged for c in self.curves)


def transmissibility_study(model: Model, beta: Grid = None, rho: Grid = None, *,
                           dof: int | None = None, system: str = "safe",
                           refine: bool = True, executor: Executor | None = None
                           ) -> TransmissibilityStudy:
    """Transmissibility of one DOF (1-based `dof`, default the driven one) of the `system`
    ("safe" or "damaged") chain for each beta (default Fig. 3's)."""
    if system not in ("safe", "damaged"):
        raise StudyInputError(f"system: expected 'safe' or 'damaged', got {system!r}")
    chain = model.safe if system == "safe" else _damaged(model)
    index = dof_index(chain, dof)
    betas = beta_values(beta, DEFAULT_TRANSMISSIBILITY_BETAS)
    rho_grid = rho_values(rho, [chain], refine=refine)
    sw = sweep(chain, rho_grid, betas, executor=executor)
    stuck = (linear.stuck_frf(chain, rho_grid)[:, index]
             if stuck_or_none(chain) is not None else None)
    return TransmissibilityStudy(model.name, system, index, chain.labels[index], rho_grid,
                                 _curves(sw, index), linear.frf(chain, rho_grid)[:, index], stuck)


# ----- damage ----------------------------------------------------------------------------------

@dataclass(frozen=True)
class DamageCase:
    """One friction ratio: safe and damaged driven-point curves, Eq. (27), its normalized form."""

    beta: float
    safe: Curve
    damaged: Curve
    error: float
    normalized_error: float


@dataclass(frozen=True)
class DamageStudy:
    """Figs. 6-13: the damage signature against beta at the driven DOF `dof` (0-based).

    `error` per case is Eq. (27) over `band` with the `difference` reading (`analysis.error`),
    `normalized_error` divides by `frictionless_error`. The fully-stuck fields are None when the
    model has no stuck system.
    """

    model: str
    damage: str
    dof: int
    label: str
    rho: NDArray[np.float64]
    band: tuple[float, float]
    difference: str
    cases: tuple[DamageCase, ...]
    frictionless: tuple[NDArray[np.complex128], NDArray[np.complex128]]
    frictionless_error: float
    fully_stuck: tuple[NDArray[np.complex128], NDArray[np.complex128]] | None
    fully_stuck_error: float | None
    fully_stuck_normalized_error: float | None

    @property
    def non_converged(self) -> int:
        """Non-converged points over all safe and damaged curves."""
        return sum(c.safe.non_converged + c.damaged.non_converged for c in self.cases)


def damage_study(model: Model, beta: Grid = None, rho: Grid = None, *,
                 band: tuple[float, float] | None = None, difference: Difference = "complex",
                 refine: bool = True, executor: Executor | None = None) -> DamageStudy:
    """Safe vs damaged driven-point transmissibility per beta (default 0.1, 1, 10) and the error
    of Eq. (27) over `band` (default: the whole rho grid), frictionless and fully stuck too."""
    safe, damaged = model.safe, _damaged(model)
    dof = safe.driven
    if damaged.driven != dof:
        raise StudyInputError(f"damage: expected the damaged chain driven at DOF {dof + 1} like "
                              f"the safe one, got DOF {damaged.driven + 1}")
    betas = beta_values(beta, DEFAULT_DAMAGE_BETAS)
    rho_grid = rho_values(rho, [safe, damaged], refine=refine)
    frictionless = (linear.frf(safe, rho_grid)[:, dof], linear.frf(damaged, rho_grid)[:, dof])
    reference = error(*frictionless, rho_grid, band=band, difference=difference)
    cases = []
    for s, d in zip(_curves(sweep(safe, rho_grid, betas, executor=executor), dof),
                    _curves(sweep(damaged, rho_grid, betas, executor=executor), dof),
                    strict=True):
        used = s.converged & d.converged
        options = {"band": band, "difference": difference, "where": used}
        cases.append(DamageCase(
            s.beta, s, d, error(s.harmonic, d.harmonic, rho_grid, **options),
            normalized_error(s.harmonic, d.harmonic, *frictionless, rho_grid, **options)))
    stuck = None
    stuck_eps = None
    if stuck_or_none(safe) is not None:
        stuck = (linear.stuck_frf(safe, rho_grid)[:, dof],
                 linear.stuck_frf(damaged, rho_grid)[:, dof])
        stuck_eps = error(*stuck, rho_grid, band=band, difference=difference)
    lo, hi = band if band is not None else (float(rho_grid[0]), float(rho_grid[-1]))
    return DamageStudy(
        model.name, model.damage_name or "damaged", dof, safe.labels[dof], rho_grid, (lo, hi),
        difference, tuple(cases), frictionless, reference, stuck, stuck_eps,
        stuck_eps / reference if stuck_eps is not None else None)
