"""The Dynamics facade: backend selection, the lean Pinocchio path, singular inverse blocks, spring defaults."""
import numpy as np
import pytest

from plant import analysis, ch4
from plant.description import Body, Link, RobotDescription, Spring
from plant.dynamics import Dynamics, inverse_blocks
from plant.model import Model
from plant.presets import preset

try:
    from plant import fast

    HAVE_PIN = fast.available()
except ImportError:  # pragma: no cover
    HAVE_PIN = False


@pytest.mark.parametrize("name", ["ch6-6link", "t3776-case2", "twolink-flexible"])
def test_auto_backend_resolution(name):
    model = Model(preset(name))
    dyn = Dynamics(model)
    assert dyn.backend == "auto"
    lumped = HAVE_PIN and fast.supports(model)
    assert dyn.backend_name == ("pinocchio" if lumped else "lagrange")
    assert Dynamics(model, backend="lagrange").backend_name == "lagrange"


def test_unknown_backend_is_refused():
    with pytest.raises(ValueError, match="unknown dynamics backend"):
        Dynamics(preset("twolink-rigid"), backend="nope")


@pytest.mark.skipif(not HAVE_PIN, reason="pin (Pinocchio) not installed")
@pytest.mark.parametrize("name", ["ch6-6link", "t3776-case2"])
def test_pinocchio_lean_forward_dynamics_matches_lagrange(name):
    """ABA through the linear map of the generalized force = the facade's M-then-solve of the Lagrange path."""
    ref, dyn = Dynamics(preset(name), backend="lagrange"), Dynamics(preset(name), backend="pinocchio")
    rng = np.random.default_rng(11)
    nt, nq = dyn.nt, dyn.nq
    for _ in range(5):
        q = rng.uniform(-2, 2, nq)
        q[nt:] *= 1e-3
        qd = rng.normal(size=nq)
        tau, volt, ext = rng.normal(size=nt) * 100, rng.normal(size=nt) * 10, rng.normal(size=nq)
        for kw in (dict(tau=tau), dict(voltage=volt), {}, dict(tau=list(tau)), dict(tau=3.0),
                   dict(tau=tau, tau_ext=ext), dict(tau=tau, voltage=volt), dict(voltage=volt, tau_ext=ext)):
            a, b = dyn.forward_dynamics(q, qd, **kw), ref.forward_dynamics(q, qd, **kw)
            assert np.linalg.norm(a - b) <= 1e-10 * np.linalg.norm(b), kw


def test_inverse_blocks_refuse_singular_inertia():
    """Fig 4.1 arm at theta2 = 90 deg without actuator inertia: I* is singular, the blocks must say so."""
    dyn = Dynamics(ch4.two_link_lumped(m=2.0, l2=0.8, Ix=0.02, Iy=0.03, Iz=0.04))
    with pytest.raises(np.linalg.LinAlgError, match="I\\* singular at this configuration"):
        dyn.blocks([0.4, np.pi / 2, 0.0, 0.0])
    b = dyn.blocks([0.4, np.pi / 2, 0.0, 0.0], inverse=False)  # the blocks themselves are fine
    assert b.A1 is None and b.Lambda1.shape == (2, 2)
    assert analysis.accessibility(dyn, [0.4, np.pi / 2]).C is None  # analysis keeps returning None there
    good = dyn.blocks([0.4, 0.3, 0.0, 0.0])
    Minv = np.linalg.inv(dyn.mass_matrix([0.4, 0.3, 0.0, 0.0]))
    np.testing.assert_allclose(good.A1, Minv[:2, :2], rtol=1e-9)
    np.testing.assert_allclose(good.C, Minv[2:, :2], rtol=1e-9, atol=1e-12)
    with pytest.raises(np.linalg.LinAlgError, match="Lambda2"):
        inverse_blocks(np.eye(2), np.zeros((2, 2)), np.diag([1.0, 0.0]))
    with pytest.raises(np.linalg.LinAlgError, match="Lambda1"):
        inverse_blocks(np.diag([1.0, 0.0]), np.zeros((0, 2)), np.zeros((0, 0)))


def test_spring_position_defaults_to_link_tip():
    body = Body(1.0, (0.4, 0.0, 0.0), ((0.01, 0, 0), (0, 0.02, 0), (0, 0, 0.02)))
    link = Link(body=body, tip=(0.8, 0.0, 0.1),
                springs=(Spring("rotation", (0, 0, 1), 50.0), Spring("rotation", (0, 1, 0), 50.0, (0.2, 0, 0))))
    payload = Body(0.5, (0.05, 0.0, 0.0), ((0.01, 0, 0), (0, 0.01, 0), (0, 0, 0.01)))  # moved by the springs
    desc = RobotDescription("tip-default", (link,), payload=payload)
    s0, s1 = desc.links[0].springs
    assert s0.position == (0.8, 0.0, 0.1) and s1.position == (0.2, 0.0, 0.0)
    assert Spring("rotation", (0, 0, 1), 50.0).position is None  # resolved by the link, not the spring
    assert RobotDescription.from_dict(desc.to_dict()) == desc
    explicit = RobotDescription("tip-explicit", (Link(body=body, tip=(0.8, 0.0, 0.1), springs=(
        Spring("rotation", (0, 0, 1), 50.0, (0.8, 0.0, 0.1)), Spring("rotation", (0, 1, 0), 50.0, (0.2, 0, 0)))),),
        payload=payload)
    q, qd = np.array([0.3, 0.01, -0.02]), np.array([0.5, 0.1, 0.2])
    a, b = Dynamics(desc, backend="lagrange"), Dynamics(explicit, backend="lagrange")
    np.testing.assert_array_equal(a.mass_matrix(q), b.mass_matrix(q))
    np.testing.assert_array_equal(a.forward_dynamics(q, qd, tau=[1.0]), b.forward_dynamics(q, qd, tau=[1.0]))
