"""Robot descriptions: every bad value is refused with a message naming its field; files load and
round-trip; the Case 1 inverse-block identities and the singular Case 1 inertia without rotor inertia."""
import json

import numpy as np
import pytest

from plant.description import (Body, FlexibleLink, Link, RobotDescription, Spring, load_description,
                               save_description)
from plant.dynamics import Dynamics
from plant.errors import DescriptionError
from plant.model import Model
from plant.presets import initial_configuration, list_presets, preset


def base_dict():
    return {
        "name": "arm",
        "gravity": [0, 0, -9.81],
        "links": [
            {"joint_type": "R", "axis": [0, 0, 1], "body": {"mass": 2.0, "com": [0.2, 0, 0], "inertia": [0.1, 0.2, 0.2]},
             "tip": [0.5, 0, 0]},
            {"joint_type": "P", "axis": [1, 0, 0], "placement_translation": [0.5, 0, 0],
             "body": {"mass": 1.0, "com": [0.1, 0, 0], "inertia": [0.01, 0.02, 0.03, 0.001, 0, 0]},
             "springs": [{"kind": "translation", "axis": [0, 1, 0], "stiffness": 1e4}], "tip": [0.3, 0, 0]},
        ],
        "payload": {"mass": 0.5},
    }


def with_change(path, value):
    d = base_dict()
    node = d
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return d


BAD = [
    (("links", 0, "body", "mass"), -1.0, "links[0].body.mass"),
    (("links", 0, "body", "mass"), "heavy", "links[0].body.mass"),
    (("links", 0, "body", "inertia"), [1.0, -2.0, 1.0], "links[0].body.inertia"),
    (("links", 0, "body", "inertia"), [[1, 2, 0], [0, 1, 0], [0, 0, 1]], "links[0].body.inertia"),
    (("links", 0, "body", "com"), [0, 0], "links[0].body.com"),
    (("links", 0, "axis"), [0, 0, 0], "links[0].axis"),
    (("links", 0, "joint_type"), "S", "links[0].joint_type"),
    (("links", 1, "springs", 0, "stiffness"), -5.0, "links[1].springs[0].stiffness"),
    (("links", 1, "springs", 0, "kind"), "twist", "links[1].springs[0].kind"),
    (("links", 1, "springs", 0, "axis"), [0, 0, 0], "links[1].springs[0].axis"),
    (("links", 1, "placement_translation"), [0, float("nan"), 0], "links[1].placement_translation"),
    (("links", 1, "placement_rotation"), [[2, 0, 0], [0, 1, 0], [0, 0, 1]], "links[1].placement_rotation"),
    (("links", 0, "joint_spring"), 0.0, "links[0].joint_spring"),
    (("gravity",), [0, 0], "gravity"),
    (("payload", "mass"), -0.1, "payload.mass"),
    (("links", 0, "colour"), "red", "links[0]"),
]


@pytest.mark.parametrize("path,value,field", BAD, ids=[b[2] + "=" + repr(b[1])[:12] for b in BAD])
def test_bad_values_name_the_field(path, value, field):
    with pytest.raises(DescriptionError) as info:
        RobotDescription.from_dict(with_change(path, value), where="arm")
    assert field in str(info.value)


def test_flexible_link_and_motor_fields_are_validated():
    with pytest.raises(DescriptionError, match="flexible.EI"):
        Link(flexible=FlexibleLink(length=1.0, mass_per_length=1.0, EI=-1.0)).validated("links[0]")
    with pytest.raises(DescriptionError, match="flexible.bending"):
        Link(flexible=FlexibleLink(length=1.0, mass_per_length=1.0, EI=1.0, bending=("x",))).validated("links[0]")
    d = base_dict()
    d["links"][0]["actuator"] = {"inertia": 1e-3, "damping": 0, "resistance": -1.0, "torque_constant": 1.0,
                                 "back_emf_constant": 1.0, "gear_ratio": 10.0}
    d["links"][1]["actuator"] = dict(d["links"][0]["actuator"], resistance=1.0)
    with pytest.raises(DescriptionError, match=r"links\[0\].actuator.*resistance"):
        RobotDescription.from_dict(d)


def test_missing_fields_and_empty_links():
    with pytest.raises(DescriptionError, match="name"):
        RobotDescription.from_dict({"links": []})
    with pytest.raises(DescriptionError, match="links"):
        RobotDescription.from_dict({"name": "x", "links": []})
    d = base_dict()
    del d["links"][1]["springs"][0]["stiffness"]
    with pytest.raises(DescriptionError, match=r"springs\[0\].*stiffness"):
        RobotDescription.from_dict(d)


def test_toml_and_json_files_load_and_errors_name_the_file(tmp_path):
    toml = tmp_path / "arm.toml"
    toml.write_text('''name = "arm"
gravity = [0.0, 0.0, -9.81]
[[links]]
axis = [0.0, 0.0, 1.0]
tip = [0.5, 0.0, 0.0]
body = { mass = 2.0, com = [0.2, 0.0, 0.0], inertia = [0.1, 0.2, 0.2] }
[[links]]
placement_translation = [0.5, 0.0, 0.0]
body = { mass = 1.0, com = [0.2, 0.0, 0.0], inertia = [0.01, 0.02, 0.02] }
springs = [ { kind = "rotation", axis = [1.0, 0.0, 0.0], stiffness = 500.0 } ]
tip = [0.4, 0.0, 0.0]
''')
    desc = load_description(toml)
    assert desc.n_theta == 2 and desc.n_beta == 1
    # the spring defaults to the link tip (a rotation about the tip point, not the link origin)
    assert desc.links[1].springs[0].position == (0.4, 0.0, 0.0)

    bad = tmp_path / "bad.toml"
    bad.write_text('name = "arm"\n[[links]\naxis = [0, 0, 1]\n')
    with pytest.raises(DescriptionError, match="bad.toml.*malformed TOML"):
        load_description(bad)
    wrong = tmp_path / "wrong.json"
    wrong.write_text(json.dumps(with_change(("links", 0, "body", "mass"), -3)))
    with pytest.raises(DescriptionError, match=r"wrong.json.*links\[0\].body.mass"):
        load_description(wrong)
    with pytest.raises(DescriptionError, match="no such file"):
        load_description(tmp_path / "missing.toml")
    yaml = tmp_path / "arm.yaml"
    yaml.write_text("name: arm")
    with pytest.raises(DescriptionError, match="unknown format"):
        load_description(yaml)


@pytest.mark.parametrize("name", [n for n, _ in list_presets()])
def test_presets_round_trip_through_json(name, tmp_path):
    """save -> load gives a description whose compiled dynamics are identical at a random state."""
    desc = preset(name)
    path = tmp_path / f"{name}.json"
    save_description(desc, path)
    again = load_description(path)
    rng = np.random.default_rng(0)
    a, b = Dynamics(desc, backend="lagrange"), Dynamics(again, backend="lagrange")
    q, qd = rng.normal(size=a.nq) * 0.1, rng.normal(size=a.nq) * 0.1
    assert np.array_equal(a.mass_matrix(q), b.mass_matrix(q))
    assert np.array_equal(a.nonlinear_effects(q, qd), b.nonlinear_effects(q, qd))
    assert again.readings == desc.readings


def test_case1_inverse_block_identities_and_singular_without_rotor_inertia():
    """A1 = J^-1, C = -J^-1, A2 = Lambda1'^-1 + J^-1 (line 2649); with J = 0 the Case 1 I* is singular
    (line 2666)."""
    name = "t3776-case1"
    dyn = Dynamics(preset(name), backend="lagrange")
    q = initial_configuration(name) + 0.02 * np.arange(12)
    b = dyn.blocks(q)
    J = np.diag(dyn.model.J)
    L1p = b.Lambda1 - J
    assert np.allclose(b.A1, np.linalg.inv(J), rtol=1e-8)
    assert np.allclose(b.C, -np.linalg.inv(J), rtol=1e-8)
    assert np.allclose(b.A2, np.linalg.inv(L1p) + np.linalg.inv(J), rtol=1e-7)
    M0 = Dynamics(preset(name, rotor_inertia=False), backend="lagrange").mass_matrix(q)
    ev = np.linalg.eigvalsh(M0)
    assert ev[0] < 1e-10 * ev[-1]  # positive semidefinite only
    with pytest.raises(np.linalg.LinAlgError, match="singular"):
        Dynamics(preset(name, rotor_inertia=False), backend="lagrange").blocks(q)


def test_description_is_immutable_and_model_counts():
    desc = RobotDescription.from_dict(base_dict())
    with pytest.raises(Exception):
        desc.name = "other"
    m = Model(desc)
    assert (m.n_theta, m.n_beta, m.nq) == (2, 1, 3)
    assert m.coordinate_names == ("theta[1]", "theta[2]", "beta[1]")


# ----------------------------------------------------------------------------------------- triangle inequality
IMPOSSIBLE = [
    ([1.0, 0.1, 0.1], r"links\[0\].body.inertia violates the triangle inequality Ixx <= Iyy \+ Izz \(Ixx = 1 > "),
    ([0.0, 0.0, 0.5], r"Izz = 0.5 > Ixx \+ Iyy = 0"),  # a moment about one axis only
    ([[8.2, 5.9, 5.9], [5.9, 8.2, 5.9], [5.9, 5.9, 8.2]],  # the Table 6.11 payload about its CoM
     r"principal moments 2.3, 2.3, 20: 20 > 2.3 \+ 2.3"),
]


@pytest.mark.parametrize("inertia,match", IMPOSSIBLE, ids=["Ixx", "Izz-only", "table6.11"])
def test_inertia_no_rigid_body_has_is_refused_naming_the_field(inertia, match):
    with pytest.raises(DescriptionError, match=match) as info:
        RobotDescription.from_dict(with_change(("links", 0, "body", "inertia"), inertia), where="arm")
    assert "arm.links[0].body.inertia" in str(info.value) and "allow_nonphysical_inertia" in str(info.value)
    d = base_dict()
    d["payload"]["inertia"] = inertia
    with pytest.raises(DescriptionError, match=r"arm.payload.inertia violates the triangle inequality"):
        RobotDescription.from_dict(d, where="arm")


@pytest.mark.parametrize("inertia", [[0.1, 0.2, 0.3], [0.0, 0.5, 0.5], [0.0, 0.0, 0.0],
                                     [0.01, 0.02, 0.03, 0.001, 0, 0]], ids=["lamina", "rod", "point", "products"])
def test_physical_and_limiting_inertias_are_accepted(inertia):
    """The limits a real body reaches (a lamina Izz = Ixx + Iyy, a rod, a point mass) pass, with round-off."""
    desc = RobotDescription.from_dict(with_change(("links", 0, "body", "inertia"), inertia))
    assert desc.inertia_problem() is None and not desc.allow_nonphysical_inertia


def test_the_opt_out_accepts_validates_and_round_trips(tmp_path):
    d = with_change(("links", 0, "body", "inertia"), [1.0, 0.1, 0.1])
    d["allow_nonphysical_inertia"] = True
    desc = RobotDescription.from_dict(d)
    assert desc.allow_nonphysical_inertia and "links[0].body.inertia" in desc.inertia_problem()
    for bad in ("yes", 1, None):
        with pytest.raises(DescriptionError, match=r"arm.allow_nonphysical_inertia must be true or false"):
            RobotDescription.from_dict(dict(d, allow_nonphysical_inertia=bad), where="arm")
    assert RobotDescription.from_dict(json.loads(json.dumps(desc.to_dict()))) == desc
    path = tmp_path / "arm.json"
    save_description(desc, path)
    assert load_description(path) == desc
    toml = tmp_path / "arm.toml"
    toml.write_text('name = "arm"\nallow_nonphysical_inertia = true\n[[links]]\ntip = [0.5, 0, 0]\n'
                    '[links.body]\nmass = 2.0\ninertia = [1.0, 0.1, 0.1]\n')
    assert load_description(toml).allow_nonphysical_inertia
    refused = tmp_path / "refused.toml"
    refused.write_text(toml.read_text().replace("allow_nonphysical_inertia = true\n", ""))
    with pytest.raises(DescriptionError, match=r"refused.toml: arm.links\[0\].body.inertia violates"):
        load_description(refused)


def test_a_description_built_in_code_is_saved_with_the_opt_out_it_needs(tmp_path):
    """Code may build what a file may not (the Ch. 4 examples: moments about one axis only); saving it
    writes the opt-out explicitly, so it reads back."""
    link = Link(body=Body(1.0, (0.2, 0.0, 0.0), (0.0, 0.0, 0.1)), tip=(0.5, 0.0, 0.0))
    desc = RobotDescription("code", (link,))
    assert not desc.allow_nonphysical_inertia and desc.inertia_problem() is not None
    with pytest.raises(DescriptionError, match=r"code.links\[0\].body.inertia"):
        desc.check_physical_inertia()
    path = tmp_path / "code.json"
    save_description(desc, path)
    again = load_description(path)
    assert again.allow_nonphysical_inertia and again.links == desc.links


@pytest.mark.parametrize("name", [n for n, _ in list_presets()])
def test_presets_waive_the_check_exactly_when_their_source_tables_need_it(name):
    """The T3-776 and Ch. 6 tables violate the inequality (adaptive-ch6.md §9 D3); the two-link arm's
    default reading does not (its hub inertias are rotor inertias), its 'body' reading does (Izz only)."""
    desc = preset(name)
    if name.startswith(("t3776", "ch6")):
        assert desc.allow_nonphysical_inertia and desc.inertia_problem() is not None
    else:
        assert not desc.allow_nonphysical_inertia and desc.inertia_problem() is None
        body = preset(name, hub_inertia="body")
        assert body.allow_nonphysical_inertia and "links[0].body.inertia" in body.inertia_problem()
