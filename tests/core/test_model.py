"""The linear SEA model against Table 1 of the paper."""

import numpy as np
import pytest

from sea_fmu.core.errors import ParameterError
from sea_fmu.core.model import load_polynomials, plant_polynomials, plant_tf
from sea_fmu.core.params import DesignWeights, MechanismParams, PIGains, SeaParams


def test_plant_from_table1():
    # P(s) = K_s (K_pv s + K_iv) / (J_A s^3 + (b_f+K_pv) s^2 + (K_s+K_iv) s), eq. (3),
    # with Table 1: (3.2056 s + 94.38) / (s^3 + 74.78 s^2 + 2020.1 s), docs/user_guide.md.
    # The paper prints 74.88 and 2021; those do not follow from Table 1
    # (b_f + K_pv = 0.0516 -> 0.0516 / 6.9e-4 = 74.78), so the code uses Table 1.
    P = plant_polynomials(SeaParams())
    lead = P.den[0]
    np.testing.assert_allclose(P.num / lead, [3.2056, 94.38], rtol=1e-4)
    np.testing.assert_allclose(P.den / lead, [1.0, 74.78, 2020.1, 0.0], rtol=1e-4)


def test_plant_against_paper_print():
    # the paper's printed P(s) (3.204 s + 94.34)/(s^3 + 74.88 s^2 + 2021 s): within 0.2 %
    P = plant_polynomials(SeaParams())
    lead = P.den[0]
    np.testing.assert_allclose(P.num / lead, [3.204, 94.34], rtol=2e-3)
    np.testing.assert_allclose((P.den / lead)[:3], [1.0, 74.88, 2021.0], rtol=2e-3)


def test_tf_matches_polynomials():
    p = SeaParams()
    w = np.logspace(-1, 3, 7)
    H = plant_tf(p)
    np.testing.assert_allclose(H(1j * w), plant_polynomials(p)(1j * w), rtol=1e-12)


def test_load_path_dc_gain():
    # G(0) = -K_s K_iv / (K_s + K_iv): the servo's integrator holds the motor angle
    p = SeaParams()
    G = load_polynomials(p)
    assert G(0.0) == pytest.approx(-p.K_s * p.K_iv / (p.K_s + p.K_iv))


@pytest.mark.parametrize("cls, field, value", [
    (SeaParams, "K_s", -1.0),
    (SeaParams, "J_A", 0.0),
    (SeaParams, "K_iv", float("nan")),
    (SeaParams, "omega_max", float("inf")),
    (SeaParams, "b_f", -0.1),
    (SeaParams, "K_pv", "fast"),
    (DesignWeights, "rho", 0.0),
    (DesignWeights, "lam", -1.0),
    (DesignWeights, "k", float("nan")),
    (PIGains, "Kp", -204.0),
    (PIGains, "Ki", -1.0),
    (MechanismParams, "spring_pretension", 0.5),
    (MechanismParams, "J_L", 0.0),
    (MechanismParams, "encoder_resolution", -1e-6),
])
def test_bad_parameters_name_the_field(cls, field, value):
    with pytest.raises(ParameterError, match=field) as info:
        cls(**{field: value})
    assert info.value.field == field
    assert isinstance(info.value, ValueError)


def test_with_rejects_unknown_names():
    with pytest.raises(ParameterError, match="K_x"):
        SeaParams().with_(K_x=1.0)
    assert SeaParams().with_(K_s=0.1).K_s == 0.1
