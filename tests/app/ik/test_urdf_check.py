"""The Python checks a URDF passes before Pinocchio reads it: one line naming file, line, element and reason."""

import pytest

from app.ik.urdf_check import MAX_BYTES, MAX_DEPTH, check_urdf, check_urdf_bytes, missing_meshes, resolve_mesh
from model.errors import InputError

LIMIT = '<limit lower="-1" upper="1" effort="10" velocity="2"/>'


def _arm(*joints: str, links=("base", "l1", "l2"), head: str = "") -> bytes:
    """A robot with one line per element, so an element's line number is its place in the file."""
    lines = [f'{head}<robot name="arm">'] + [f'  <link name="{link}"/>' for link in links] + [f"  {j}" for j in joints] + ["</robot>"]
    return "\n".join(lines).encode()


def _joint(name, parent, child, extra=LIMIT, kind="revolute"):
    return f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>{extra}</joint>'


GOOD = (_joint("j1", "base", "l1", '<origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 0 1"/>' + LIMIT),
        _joint("j2", "l1", "l2", '<origin xyz="0 0 0.3"/><axis xyz="0 1 0"/>' + LIMIT))


def test_a_sound_arm_passes_with_its_links_root_first():
    summary = check_urdf_bytes(_arm(GOOD[1], GOOD[0]), "arm.urdf")
    assert summary.name == "arm" and summary.links == ("base", "l1", "l2") and summary.meshes == ()


def test_the_shipped_iiwa_passes():
    from app.ik.robot import IIWA14_URDF

    assert len(check_urdf(IIWA14_URDF).links) == 9


@pytest.mark.parametrize(
    "data, message",
    [
        (_arm(GOOD[0], _joint("j2", "l1", "l9")), 'arm.urdf line 6: <joint name="j2">: child link "l9" is not defined'),
        (_arm(GOOD[0], _joint("j2", "l8", "l2")), 'arm.urdf line 6: <joint name="j2">: parent link "l8" is not defined'),
        (_arm(GOOD[0], '<joint name="j2" type="revolute"><child link="l2"/></joint>'), 'line 6: <joint name="j2">: no <parent link'),
        (_arm(GOOD[0], _joint("j2", "l1", "l2", kind="hinge")), 'line 6: <joint name="j2">: has type "hinge" (known: revolute'),
        (_arm(GOOD[0], '<joint name="j2"><parent link="l1"/><child link="l2"/></joint>'), 'line 6: <joint name="j2">: has no type'),
        (_arm(GOOD[0], _joint("j2", "l1", "l2", extra="")), 'line 6: <joint name="j2">: a revolute joint needs <limit lower='),
        (_arm(GOOD[0], _joint("j2", "l1", "l2", '<limit effort="1" velocity="1"/>')), "<limit> of <joint name=\"j2\">: no lower and no upper"),
        (_arm(GOOD[0], _joint("j2", "l1", "l2", '<limit lower="0" upper="1" effort="1"/>')), "no velocity"),
        (_arm(GOOD[0], _joint("j2", "l1", "l2", '<limit lower="2" upper="1" effort="1" velocity="1"/>')), 'lower="2" is above upper="1"'),
        (_arm(GOOD[0], _joint("j2", "l1", "l2", '<limit lower="0" upper="1" effort="-5" velocity="1"/>')), 'effort="-5" is negative'),
        (_arm(GOOD[0], _joint("j2", "l1", "l2", '<limit lower="0" upper="nan" effort="1" velocity="1"/>')), 'upper="nan" is not a finite number'),
        (_arm(GOOD[0], _joint("j2", "l1", "l2", '<origin xyz="0 0"/>' + LIMIT)), 'line 6: <origin> of <joint name="j2">: xyz="0 0" needs 3 numbers, found 2'),
        (_arm(GOOD[0], _joint("j2", "l1", "l2", '<origin rpy="0 1e999 0"/>' + LIMIT)), 'rpy="0 1e999 0" is not 3 finite numbers'),
        (_arm(GOOD[0], _joint("j2", "l1", "l2", '<origin xyz="0 ${d} 0"/>' + LIMIT)), "xacro file? expand it with xacro first"),
        (_arm(GOOD[0], _joint("j2", "l1", "l2", '<axis xyz="0 0 0"/>' + LIMIT)), 'the axis xyz="0 0 0" has (next to) zero length'),
        (_arm(GOOD[0], _joint("j2", "l1", "l2", '<axis xyz="1e-320 0 0"/>' + LIMIT)), 'xyz="1e-320 0 0" has (next to) zero length'),
        (_arm(GOOD[0], _joint("j2", "l1", "l2", '<origin xyz="1e308 0 0"/>' + LIMIT)), 'xyz="1e308 0 0" is beyond ±1e+06 (metres or radians)'),
        (_arm(GOOD[0], _joint("j2", "l1", "l2", '<limit lower="1e300" upper="1e301" effort="1" velocity="1"/>')), 'lower="1e300" is beyond'),
        (_arm(GOOD[0], _joint("j2", "l1", "l2", '<axis xyz="0 0 inf"/>' + LIMIT)), '<axis> of <joint name="j2">: xyz="0 0 inf"'),
        (_arm(GOOD[0], _joint("j2", "l1", "l1")), 'line 6: <joint name="j2">: parent and child are the same link "l1"'),
        (_arm(GOOD[0], _joint("j1", "l1", "l2")), 'line 6: <joint name="j1">: a second joint of that name (the first is on line 5)'),
        (_arm(*GOOD, links=("base", "l1", "l1", "l2")), 'line 4: <link name="l1">: a second link of that name (the first is on line 3)'),
        (_arm(GOOD[0], _joint("j2", "base", "l1")), 'line 6: <joint name="j2">: link "l1" already has a parent (joint "j1" on line 5)'),
        (_arm(GOOD[0]), 'line 4: <link name="l2">: a second root link (the first is "base")'),
        (_arm(_joint("j1", "l2", "l1"), _joint("j2", "l1", "l2")), 'line 5: <joint name="j1">: link "l1" is not in the tree under the root link "base": its chain of parent links goes round'),
        (_arm(_joint("j1", "l1", "base"), _joint("j2", "base", "l1"), links=("base", "l1")), "the joints form a cycle through link"),
        (_arm(*GOOD, links=("base", "l1", "l2", "")), 'line 5: <link name="">: a link without a name'),
        (b'<robot name="arm">\n</robot>', 'arm.urdf line 1: <robot name="arm">: no <link> elements'),
        (b'<robot>\n<link name="a"/></robot>', "arm.urdf line 1: <robot>: <robot> needs a name"),
        (b'<?xml version="1.0"?>\n<sdf version="1.6"/>', 'arm.urdf line 2: <sdf>: the root element must be <robot name="...">'),
        (b'<robot name="a">\n  <link name="a">\n</robot>', "arm.urdf line 3: not well-formed XML (mismatched tag, column 3)"),
        (b"", "arm.urdf line 1: not well-formed XML (no element found"),
        (b"<robot", "arm.urdf line 1: not well-formed XML"),
        (_arm(*GOOD, links=("base", 'l1"<', "l2")), "arm.urdf line 3: not well-formed XML (not well-formed (invalid token), column 18)"),
        (_arm(*GOOD, links=("base", "l1", "l&#10;1", "l2")), r'line 4: <link name="l\n1">: a link name with spaces or control'),  # one line
        (_arm(*GOOD, links=("base", "l1", "l\r2", "l2")), 'line 4: <link name="l 2">: a link name with spaces'),  # found by fuzzing
    ],
)
def test_each_problem_is_one_line_naming_line_element_and_reason(data, message):
    with pytest.raises(InputError) as info:
        check_urdf_bytes(data, "arm.urdf")
    text = str(info.value)
    assert message in text and text.startswith("arm.urdf") and "\n" not in text


@pytest.mark.parametrize(
    "head",
    [
        '<!DOCTYPE robot [<!ENTITY a "aaaaaaaaaa"><!ENTITY b "&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;">]>\n',  # billion laughs, shortened
        '<!DOCTYPE robot [<!ENTITY passwd SYSTEM "file:///etc/passwd">]>\n',
        '<!DOCTYPE robot SYSTEM "http://example.com/robot.dtd">\n',
    ],
)
def test_hostile_xml_is_refused_before_any_entity_is_expanded(head):
    with pytest.raises(InputError, match=r"arm.urdf line 1: a <!DOCTYPE> or <!ENTITY> declaration; URDF files need none"):
        check_urdf_bytes(_arm(*GOOD, head=head), "arm.urdf")


def test_a_huge_file_is_refused_before_it_is_read(tmp_path):
    path = tmp_path / "huge.urdf"
    with open(path, "wb") as fh:
        fh.truncate(MAX_BYTES + 1)
    with pytest.raises(InputError, match=r"huge.urdf is 16.0 MiB; robot descriptions over 16 MiB are refused"):
        check_urdf(path)
    with pytest.raises(InputError, match="over 16 MiB"):
        check_urdf_bytes(b" " * (MAX_BYTES + 1), "x.urdf")


def test_deep_nesting_is_a_clean_answer_not_a_recursion_error():
    deep = b'<robot name="r"><link name="a"><visual>' + b"<g>" * 50_000 + b"</g>" * 50_000 + b"</visual></link></robot>"
    assert check_urdf_bytes(deep, "deep.urdf").links == ("a",)


def _chain(n: int) -> bytes:
    joints = [_joint(f"j{i}", f"l{i - 1}", f"l{i}", kind="fixed", extra="") for i in range(1, n + 1)]
    return _arm(*joints, links=[f"l{i}" for i in range(n + 1)])


def test_a_chain_deeper_than_pinocchio_survives_is_refused():
    assert len(check_urdf_bytes(_chain(MAX_DEPTH), "arm.urdf").links) == MAX_DEPTH + 1
    with pytest.raises(InputError, match=rf'arm.urdf line {2 * MAX_DEPTH + 4}: <joint name="j{MAX_DEPTH + 1}">: '
                                         rf'link "l{MAX_DEPTH + 1}" is {MAX_DEPTH + 1} joints from the root; chains over {MAX_DEPTH}'):
        check_urdf_bytes(_chain(MAX_DEPTH + 1), "arm.urdf")


def test_effort_and_velocity_need_only_be_finite_and_not_negative():
    limit = '<limit lower="-1" upper="1" effort="1e30" velocity="1e12"/>'
    assert check_urdf_bytes(_arm(GOOD[0], _joint("j2", "l1", "l2", limit)), "arm.urdf").links == ("base", "l1", "l2")


def test_transmissions_and_gazebo_joints_are_not_robot_joints():
    extra = '<transmission name="t"><joint name="j1"><hardwareInterface>x</hardwareInterface></joint></transmission>'
    assert check_urdf_bytes(_arm(*GOOD, extra), "arm.urdf").links == ("base", "l1", "l2")


def test_mesh_files_resolve_relative_package_and_file_names(tmp_path):
    pkg = tmp_path / "ws" / "src" / "my_arm"
    (pkg / "meshes").mkdir(parents=True)
    (pkg / "urdf").mkdir()
    (pkg / "meshes" / "base.stl").write_bytes(b"solid")
    (tmp_path / "abs.stl").write_bytes(b"solid")
    urdf = pkg / "urdf" / "arm.urdf"
    visual = ('<link name="{}"><visual><geometry><mesh filename="{}"/></geometry></visual>'
              '<collision><geometry><mesh filename="{}"/></geometry></collision></link>')
    links = [visual.format("base", "package://my_arm/meshes/base.stl", "../meshes/base.stl"),
             visual.format("l1", f"file://{tmp_path / 'abs.stl'}", "package://other_pkg/meshes/l1.stl"),
             visual.format("l2", "meshes/l2.stl", "https://example.com/l2.stl")]
    xml = '<robot name="arm">' + "".join(links) + GOOD[0] + GOOD[1] + "</robot>"
    urdf.write_text(xml)
    summary = check_urdf(urdf)
    assert len(summary.meshes) == 6
    assert resolve_mesh("package://my_arm/meshes/base.stl", urdf) == (pkg / "meshes" / "base.stl").resolve()
    assert resolve_mesh("package://other_pkg/x.stl", urdf) is None
    assert missing_meshes(summary.meshes, urdf) == ("package://other_pkg/meshes/l1.stl", "meshes/l2.stl", "https://example.com/l2.stl")
