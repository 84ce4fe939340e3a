"""sim.model: the matrices of Eqs. (4)-(6) and (18)-(26), damage operations, bad input."""

from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from sim.model import Chain, Element, ModelError, Structure, paper_structure
from sim.model_config import load_model_file

PRESETS = Path(__file__).resolve().parents[2] / "configs" / "paper"
EXACT = {"rtol": 1e-15, "atol": 1e-17}  # equal up to the rounding of a sum of two terms


def preset(name: str):
    return load_model_file(PRESETS / f"{name}.yaml")


def test_chain_matrices_of_fig1a_with_an_extra_element() -> None:
    s = Structure.chain([1.0, 2.0, 3.0], [10.0, 20.0, 30.0], [0.1, 0.2, 0.3])
    s = s.with_elements(Element(0, 2, 5.0, 0.5))
    m, k, c = s.matrices()
    assert_allclose(m, np.diag([1.0, 2.0, 3.0]), **EXACT)
    assert_allclose(k, [[35, -20, -5], [-20, 50, -30], [-5, -30, 35]], **EXACT)
    assert_allclose(c, [[0.8, -0.2, -0.5], [-0.2, 0.5, -0.3], [-0.5, -0.3, 0.8]], **EXACT)
    assert s.labels == ("x1", "x2", "x3")


def test_from_structure_normalizes_by_the_reference() -> None:
    m_ref, k_ref = 2.0, 50.0
    s = Structure.chain([4.0, 2.0], [200.0, 50.0], [3.0, 1.0])
    chain = Chain.from_structure(s, driven=1, contact=0, reference_mass=m_ref,
                                 reference_stiffness=k_ref)
    assert_allclose(chain.mass, np.diag([2.0, 1.0]), **EXACT)
    assert_allclose(chain.stiffness, [[5, -1], [-1, 1]], **EXACT)
    assert_allclose(chain.damping, np.array([[4, -1], [-1, 1]]) / 10.0, **EXACT)


@pytest.mark.parametrize(("lam", "gamma", "alpha", "c"), [(4, 5, 0, 0.01), (0.1, 0.1, 2.7, 0.3)])
def test_paper_structure_eqs_4_to_6(lam: float, gamma: float, alpha: float, c: float) -> None:
    chain = Chain.from_structure(paper_structure(lam=lam, gamma=gamma, alpha=alpha, c=c), driven=1)
    assert_allclose(chain.mass, np.diag([gamma, 1]), **EXACT)
    assert_allclose(chain.stiffness, [[1 + lam, -1], [-1, 1]], **EXACT)
    assert_allclose(chain.damping, c * np.array([[1 + alpha, -1], [-1, 1]]), **EXACT)


@pytest.mark.parametrize(("name", "alpha", "eta"), [("connectivity-1", 2.7, 0.02),
                                                    ("connectivity-2", 22, 0.17)])
def test_connectivity_matrices_eqs_18_to_20(name: str, alpha: float, eta: float) -> None:
    lam, gamma, nu, delta = 0.1, 0.1, 0.5, 0.15
    model = preset(name)
    c = model.safe.damping[1, 1]  # c / sqrt(m k) of the preset
    safe, damaged = model.safe, model.damaged
    assert_allclose(safe.mass, np.diag([gamma, 1 + delta]), **EXACT)
    assert_allclose(safe.stiffness, [[1 + lam, -1], [-1, 1]], **EXACT)
    assert_allclose(safe.damping, c * np.array([[1 + alpha, -1], [-1, 1]]), **EXACT)
    assert_allclose(damaged.mass, np.diag([gamma, 1, delta]), **EXACT)
    assert_allclose(damaged.stiffness, [[1 + lam, -1, 0], [-1, 1 + nu, -nu], [0, -nu, nu]],
                    **EXACT)
    assert_allclose(damaged.damping,
                    c * np.array([[1 + alpha, -1, 0], [-1, 1 + eta, -eta], [0, -eta, eta]]),
                    **EXACT)


def test_configuration_1_stuck_matrices_eqs_21_to_23() -> None:
    model = preset("connectivity-1")
    c, nu, delta, eta = model.safe.damping[1, 1], 0.5, 0.15, 0.02
    safe, damaged = model.safe.stuck(), model.damaged.stuck()
    assert_allclose(safe.mass, [[1 + delta]], **EXACT)
    assert_allclose(safe.stiffness, [[1]], **EXACT)
    assert_allclose(safe.damping, [[c]], **EXACT)
    assert_allclose(damaged.mass, np.diag([1, delta]), **EXACT)
    assert_allclose(damaged.stiffness, [[1 + nu, -nu], [-nu, nu]], **EXACT)
    assert_allclose(damaged.damping, c * np.array([[1 + eta, -eta], [-eta, eta]]), **EXACT)
    assert (safe.driven, damaged.driven, damaged.labels) == (0, 0, ("x2", "x3"))


def test_configuration_2_stuck_matrices_eqs_24_to_26() -> None:
    model = preset("connectivity-2")
    lam, gamma, alpha = 0.1, 0.1, 22
    c, nu, delta, eta = model.safe.damping[1, 1], 0.5, 0.15, 0.17
    safe, damaged = model.safe.stuck(), model.damaged.stuck()
    assert_allclose(safe.mass, [[gamma]], **EXACT)
    assert_allclose(safe.stiffness, [[1 + lam]], **EXACT)
    assert_allclose(safe.damping, [[c * (1 + alpha)]], **EXACT)
    assert_allclose(damaged.mass, np.diag([gamma, delta]), **EXACT)
    assert_allclose(damaged.stiffness, np.diag([1 + lam, nu]), **EXACT)
    assert_allclose(damaged.damping, c * np.diag([1 + alpha, eta]), **EXACT)
    assert (safe.driven, damaged.driven, damaged.labels) == (0, 0, ("x1", "x3"))


@pytest.mark.parametrize(("name", "alpha"), [("damping-1", 468), ("damping-2", 2.5)])
def test_damping_reduction_matrices(name: str, alpha: float) -> None:
    """Sec. 3.2: Eqs. (4)-(6) with alpha^D = 0.1 alpha^S; M and K unchanged."""
    model = preset(name)
    c = model.safe.damping[1, 1]
    assert_allclose(model.damaged.damping, c * np.array([[1 + 0.1 * alpha, -1], [-1, 1]]),
                    rtol=1e-14)
    assert_allclose(model.damaged.stiffness, model.safe.stiffness, **EXACT)
    assert_allclose(model.damaged.mass, model.safe.mass, **EXACT)


def test_frictionless_and_read_only() -> None:
    chain = preset("fig2").safe
    assert chain.frictionless().contact is None and chain.contact == 0
    with pytest.raises(ValueError, match="read-only"):
        chain.mass[0, 0] = 2.0


def test_detach_and_scale() -> None:
    s = Structure.chain([1.0, 3.0], [1.0, 2.0], [0.1, 0.2])
    d = s.detach(1, 1.0, k=4.0, c=0.4, label="member")
    assert d.masses == (1.0, 2.0, 1.0) and d.labels == ("x1", "x2", "member")
    assert d.elements[-1] == Element(2, 1, 4.0, 0.4)
    scaled = s.scale_element(0, k_factor=0.5, c_factor=0.0)
    assert scaled.elements[0] == Element(0, None, 0.5, 0.0)
    assert scaled.elements[1] == s.elements[1]


def chain2(**kw) -> Chain:
    args = {"mass": np.eye(2), "stiffness": np.array([[2.0, -1], [-1, 1]]),
            "damping": np.zeros((2, 2)), "driven": 1, "contact": 0}
    return Chain(**{**args, **kw})


BAD = [
    (lambda: Structure((1.0, -2.0), ()), r"masses\[2\]: expected a finite value > 0, got -2.0"),
    (lambda: Structure((np.nan,), ()), r"masses\[1\]: expected a finite value > 0, got nan"),
    (lambda: Structure((), ()), r"masses: expected at least one mass"),
    (lambda: Structure((1.0,), (Element(1, None, 1, 0),)), r"elements\[1\]\.a: expected a mass"),
    (lambda: Structure((1.0, 1.0), (Element(0, 0, 1, 0),)), r"elements\[1\]\.b: expected ground"),
    (lambda: Structure((1.0,), (Element(0, None, -1, 0),)), r"elements\[1\]\.k: expected a fin"),
    (lambda: Structure((1.0,), (Element(0, None, 1, -1),)), r"elements\[1\]\.c: expected a fin"),
    (lambda: Structure((1.0,), (), ("a", "b")), r"labels: expected 1 labels"),
    (lambda: Structure.chain([1, 1], [1], [0, 0]), r"k: expected 2 values \(one per mass\)"),
    (lambda: Structure.chain([1, 1], [1, 1], [0]), r"c: expected 2 values \(one per mass\)"),
    (lambda: chain2(damping=np.eye(3)), r"damping: expected a 2 x 2 matrix, got \(3, 3\)"),
    (lambda: chain2(stiffness=np.array([[2.0, -1], [0, 1]])), r"stiffness: expected a symmetric"),
    (lambda: chain2(mass=np.diag([1.0, -1.0])), r"mass: expected a positive definite matrix"),
    (lambda: chain2(driven=2), r"driven: expected a DOF in 1..2, got 3"),
    (lambda: chain2(contact=-1), r"contact: expected a DOF in 1..2 or none, got 0"),
    (lambda: chain2(mu=0.9), r"mu: expected a value >= 1, got 0.9"),
    (lambda: chain2(mu=np.nan), r"mu: expected a value >= 1, got nan"),
    (lambda: chain2(contact=None).stuck(), r"contact: expected a contact DOF"),
    (lambda: chain2(contact=1).stuck(), r"contact: expected a contact DOF other than the driven"),
    (lambda: Chain.from_structure(Structure((1.0,), ()), driven=0, reference_mass=0),
     r"reference_mass: expected a value > 0, got 0"),
    (lambda: Chain.from_structure(Structure((1.0,), ()), driven=0, reference_stiffness=-1),
     r"reference_stiffness: expected a value > 0, got -1"),
    (lambda: Structure((1.0, 2.0), ()).detach(2, 0.5, 1, 0), r"detach.mass: expected a mass"),
    (lambda: Structure((1.0, 2.0), ()).detach(1, 2.0, 1, 0), r"detach.part_mass: expected 0 <"),
    (lambda: Structure((1.0,), ()).scale_element(0), r"scale.element: expected an element index"),
    (lambda: Structure.chain([1], [1], [1]).scale_element(0, k_factor=-1), r"scale.k_factor"),
    (lambda: Structure.chain([1], [1], [1]).scale_element(0, c_factor=-1), r"scale.c_factor"),
    (lambda: paper_structure(lam=-1, gamma=1, alpha=0, c=0), r"lambda: expected a finite value"),
    (lambda: paper_structure(lam=1, gamma=0, alpha=0, c=0), r"gamma: expected a value > 0, got 0"),
    (lambda: paper_structure(lam=1, gamma=1, alpha=0, c=np.inf), r"c: expected a finite value"),
]


@pytest.mark.parametrize(("call", "match"), BAD)
def test_bad_input(call, match: str) -> None:
    with pytest.raises(ModelError, match=match):
        call()


def test_model_error_is_a_value_error() -> None:
    assert issubclass(ModelError, ValueError)
