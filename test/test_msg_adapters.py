"""Tests of msg_adapters: message round trips and every rejection reason, with real messages."""

import pickle
import struct
from types import SimpleNamespace

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import Point, Pose, PoseArray, PoseStamped, Quaternion, WrenchStamped
from grasp_planner.core import Contact, ContactModel, Grasp, InvalidInputError
from grasp_planner.core.hands import ParallelJaw
from grasp_planner.planning.parameters import from_values
import msg_adapters as ma
from msg_adapters import errors
from msg_adapters.hands import hand_markers
import numpy as np
import pytest
from sensor_msgs.msg import PointCloud2, PointField
from std_msgs.msg import Float64MultiArray, Header
from visualization_msgs.msg import Marker

WORLD = 'world'
OBJECT = 'object'


def rotation_about(axis, angle):
    """Rodrigues rotation matrix about a (not necessarily unit) axis by angle [rad]."""
    k = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    cross = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * cross + (1 - np.cos(angle)) * cross @ cross


def object_pose():
    """Return a non-trivial T_world_object: rotated about a skew axis, translated."""
    return ma.Transform(rotation_about([1.0, -2.0, 0.5], 2.1), [0.4, -0.3, 1.2])


def tripod_contacts(model=ContactModel.HARD_FINGER, friction=0.5, torsional_friction=0.0):
    """Three contacts 120 degrees apart in the object's xy plane, normals to the centre."""
    contacts = []
    for angle in 2 * np.pi * np.arange(3) / 3 + 0.3:
        outward = np.array([np.cos(angle), np.sin(angle), 0.1 * angle])
        outward /= np.linalg.norm(outward)
        contacts.append(Contact(0.05 * outward + [0.01, 0.02, 0.03], -outward, friction, model,
                                torsional_friction, tangent=[0.2, 0.1, 1.0]))
    return contacts


def header(frame_id, sec=12, nanosec=345):
    """Return a Header in frame_id."""
    return Header(frame_id=frame_id, stamp=Time(sec=sec, nanosec=nanosec))


def pose_msg(position, quaternion):
    """Return a Pose from a position and an (x, y, z, w) quaternion."""
    x, y, z, w = quaternion
    return Pose(position=Point(x=float(position[0]), y=float(position[1]),
                               z=float(position[2])),
                orientation=Quaternion(x=float(x), y=float(y), z=float(z), w=float(w)))


def assert_same_contacts(actual, expected, atol=1e-9):
    """Contacts agree in position, normal, tangent and parameters."""
    assert len(actual) == len(expected)
    for a, e in zip(actual, expected):
        np.testing.assert_allclose(a.position, e.position, atol=atol)
        np.testing.assert_allclose(a.normal, e.normal, atol=atol)
        np.testing.assert_allclose(a.tangent, e.tangent, atol=atol)
        assert a.friction == e.friction and a.model == e.model
        assert a.torsional_friction == e.torsional_friction


def reason(excinfo):
    """Return the reason code of a caught RejectedInput."""
    return excinfo.value.reason_code


# --- RejectedInput -------------------------------------------------------------------------

def test_rejected_input_is_the_core_invalid_input_error_and_a_value_error():
    error = ma.RejectedInput('non_finite', 'x is NaN')
    assert isinstance(error, InvalidInputError) and isinstance(error, ValueError)
    assert error.reason_code == 'non_finite' and error.message == 'x is NaN'
    assert 'non_finite' in str(error) and 'x is NaN' in str(error)
    copy = pickle.loads(pickle.dumps(error))
    assert copy.reason_code == 'non_finite' and copy.message == 'x is NaN'


def test_rejected_input_requires_snake_case_reason():
    with pytest.raises(ValueError):
        ma.RejectedInput('Not Snake', 'message')
    assert all(errors._SNAKE_CASE.match(code) for code in ma.REASON_CODES)


# --- quaternions and transforms ------------------------------------------------------------

def test_quaternion_matrix_round_trip_over_random_rotations():
    rng = np.random.default_rng(7)
    quaternions = rng.normal(size=(200, 4))
    quaternions /= np.linalg.norm(quaternions, axis=1)[:, None]
    for q in quaternions:
        rotation = ma.quaternion_to_matrix(q)
        np.testing.assert_allclose(rotation.T @ rotation, np.eye(3), atol=1e-12)
        assert np.linalg.det(rotation) == pytest.approx(1.0)
        back = ma.matrix_to_quaternion(rotation)
        assert back[3] >= 0.0
        np.testing.assert_allclose(back, q if q[3] >= 0 else -q, atol=1e-12)
    np.testing.assert_allclose(ma.quaternions_to_matrices(quaternions)[5],
                               ma.quaternion_to_matrix(quaternions[5]), atol=1e-15)


def test_quaternion_to_matrix_known_value():
    half = np.sqrt(0.5)
    np.testing.assert_allclose(ma.quaternion_to_matrix([0, 0, half, half]),
                               [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-15)


def test_matrix_to_quaternion_near_half_turns():
    for axis in ([1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0], [1, -1, 1]):
        rotation = rotation_about(axis, np.pi - 1e-9)
        np.testing.assert_allclose(ma.quaternion_to_matrix(ma.matrix_to_quaternion(rotation)),
                                   rotation, atol=1e-9)


def test_quaternion_within_tolerance_is_renormalized():
    q = ma.normalize_quaternion([0.0, 0.0, 0.0, 1.004])
    np.testing.assert_allclose(q, [0, 0, 0, 1])
    np.testing.assert_allclose(ma.quaternion_to_matrix([0, 0, 0, 0.996]), np.eye(3))


@pytest.mark.parametrize('q, code', [
    ([0.0, 0.0, 0.0, 1.1], 'bad_quaternion'),
    ([0.0, 0.0, 0.0, 0.0], 'bad_quaternion'),
    ([1e200, 0.0, 0.0, 1.0], 'bad_quaternion'),
    ([0.0, 0.0, 0.0], 'bad_quaternion'),
    ([np.nan, 0.0, 0.0, 1.0], 'non_finite'),
    ([0.0, np.inf, 0.0, 1.0], 'non_finite'),
])
def test_quaternion_rejections(q, code):
    with pytest.raises(ma.RejectedInput) as caught:
        ma.quaternion_to_matrix(q)
    assert reason(caught) == code
    if len(q) == 4:
        with pytest.raises(ma.RejectedInput) as caught:
            ma.quaternions_to_matrices([[0.0, 0.0, 0.0, 1.0], q])
        assert reason(caught) == code and 'quaternion 1' in caught.value.message


def test_matrix_to_quaternion_refuses_reflections_and_non_rotations():
    with pytest.raises(ValueError):
        ma.matrix_to_quaternion(np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(ValueError):
        ma.matrix_to_quaternion(2 * np.eye(3))
    with pytest.raises(ValueError):
        ma.matrix_to_quaternion(np.full((3, 3), np.nan))


def test_matrices_to_quaternions_is_matrix_to_quaternion_per_row():
    # Every Shepperd pivot (w, x, y, z largest), half turns about each axis and the identity.
    rng = np.random.default_rng(11)
    quaternions = rng.normal(size=(300, 4))
    quaternions /= np.linalg.norm(quaternions, axis=1)[:, None]
    rotations = [ma.quaternion_to_matrix(q) for q in quaternions]
    rotations += [np.diag(d) for d in ([1.0, -1.0, -1.0], [-1.0, 1.0, -1.0], [-1.0, -1.0, 1.0],
                                       [1.0, 1.0, 1.0])]
    batch = ma.matrices_to_quaternions(np.array(rotations))
    assert batch.shape == (len(rotations), 4) and np.all(batch[:, 3] >= 0.0)
    np.testing.assert_allclose(ma.quaternions_to_matrices(batch), np.array(rotations),
                               atol=1e-12)
    for rotation, q in zip(rotations, batch):
        np.testing.assert_array_equal(ma.matrix_to_quaternion(rotation), q)
    bad = np.array([np.eye(3), np.diag([1.0, 1.0, -1.0])])
    with pytest.raises(ValueError, match='not a proper rotation'):
        ma.matrices_to_quaternions(bad)
    with pytest.raises(ValueError, match='finite'):
        ma.matrices_to_quaternions(np.array([np.eye(3), np.full((3, 3), np.nan)]))


def test_transforms_to_poses_is_transform_to_pose_of_each_composition():
    rng = np.random.default_rng(12)
    left = object_pose()
    quaternions = rng.normal(size=(25, 4))
    rotations = ma.quaternions_to_matrices(quaternions / np.linalg.norm(quaternions, axis=1)[
        :, None])
    translations = rng.normal(size=(25, 3))
    poses = ma.transforms_to_poses(left, rotations, translations)
    assert len(poses) == 25
    for pose, rotation, translation in zip(poses, rotations, translations):
        expected = ma.transform_to_pose(left @ ma.Transform(rotation, translation))
        for got, want in ((pose.position, expected.position),
                          (pose.orientation, expected.orientation)):
            for name in ('x', 'y', 'z', 'w') if hasattr(got, 'w') else ('x', 'y', 'z'):
                assert getattr(got, name) == pytest.approx(getattr(want, name), abs=1e-15)
    assert ma.transforms_to_poses(None, np.zeros((0, 3, 3)), np.zeros((0, 3))) == []
    with pytest.raises(ValueError, match='finite'):
        ma.transforms_to_poses(left, rotations[:1], [[np.inf, 0.0, 0.0]])
    with pytest.raises(ValueError, match='2 rotations for 1 translations'):
        ma.transforms_to_poses(left, rotations[:2], translations[:1])


def test_pose_transform_round_trip_and_unpacking():
    transform = object_pose()
    pose = ma.transform_to_pose(transform)
    rotation, translation = ma.pose_to_transform(pose)
    np.testing.assert_allclose(rotation, transform.rotation, atol=1e-12)
    np.testing.assert_allclose(translation, [0.4, -0.3, 1.2])
    again = ma.transform_to_pose((rotation, translation))
    assert again.orientation.w >= 0.0
    assert again.position == pose.position and again.orientation == pose.orientation


def test_transform_algebra():
    a, b = object_pose(), ma.Transform(rotation_about([0, 1, 1], -0.7), [1.0, 2.0, 3.0])
    points = np.random.default_rng(3).normal(size=(5, 3))
    np.testing.assert_allclose((a @ b).apply(points), a.apply(b.apply(points)), atol=1e-12)
    np.testing.assert_allclose(a.inverse().apply(a.apply(points)), points, atol=1e-12)
    np.testing.assert_allclose(a.rotate(points), points @ a.rotation.T)
    with pytest.raises(ValueError):
        ma.Transform(np.eye(3), [np.nan, 0, 0])
    with pytest.raises(ValueError):
        ma.Transform(np.eye(2), [0, 0])


def test_pose_stamped_to_transform():
    msg = PoseStamped(header=header(WORLD), pose=ma.transform_to_pose(object_pose()))
    transform = ma.pose_stamped_to_transform(msg, WORLD)
    np.testing.assert_allclose(transform.rotation, object_pose().rotation, atol=1e-12)
    msg.header.frame_id = 'map'
    with pytest.raises(ma.RejectedInput) as caught:
        ma.pose_stamped_to_transform(msg, WORLD)
    assert reason(caught) == 'unknown_frame' and "'world'" in caught.value.message


def test_pose_with_nan_position_is_rejected():
    with pytest.raises(ma.RejectedInput) as caught:
        ma.pose_to_transform(pose_msg([np.nan, 0, 0], [0, 0, 0, 1]))
    assert reason(caught) == 'non_finite'


# --- PoseArray candidates ------------------------------------------------------------------

def candidates_kwargs(**overrides):
    """Keyword arguments shared by the candidate parsers."""
    kwargs = {'world_frame': WORLD, 'object_frame': OBJECT, 'object_transform': object_pose(),
              'friction': 0.5, 'model': ContactModel.HARD_FINGER, 'torsional_friction': 0.0}
    kwargs.update(overrides)
    return kwargs


def test_contacts_pose_array_round_trip_in_object_frame():
    contacts = tripod_contacts()
    msg = ma.contacts_to_pose_array(contacts, header(OBJECT))
    assert msg.header.frame_id == OBJECT and len(msg.poses) == 3
    assert_same_contacts(ma.pose_array_to_contacts(msg, **candidates_kwargs()), contacts)


def test_world_frame_candidates_are_brought_to_the_object_frame():
    contacts = tripod_contacts(ContactModel.SOFT_FINGER, 0.8, 0.01)
    world = ma.contacts_to_pose_array(contacts, header(WORLD), object_pose())
    first = world.poses[0]
    expected = object_pose().apply(contacts[0].position)
    np.testing.assert_allclose([first.position.x, first.position.y, first.position.z],
                               expected, atol=1e-12)
    parsed = ma.pose_array_to_contacts(world, **candidates_kwargs(
        friction=0.8, model='soft_finger', torsional_friction=0.01))
    assert_same_contacts(parsed, contacts)
    # Parsed as if in the object frame, the same poses give different contacts.
    world.header.frame_id = OBJECT
    moved = ma.pose_array_to_contacts(world, **candidates_kwargs(
        friction=0.8, model='soft_finger', torsional_friction=0.01))
    assert not np.allclose(moved[0].position, contacts[0].position)


def test_pose_axes_become_normal_and_tangent():
    half = np.sqrt(0.5)
    # Rotation of +90 degrees about x: the frame's z axis is world -y, its x axis world x.
    msg = PoseArray(header=header(OBJECT), poses=[pose_msg([1, 2, 3], [half, 0, 0, half])])
    (contact,) = ma.pose_array_to_contacts(msg, **candidates_kwargs())
    np.testing.assert_allclose(contact.normal, [0, -1, 0], atol=1e-12)
    np.testing.assert_allclose(contact.tangent, [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(contact.position, [1, 2, 3])


def test_equal_frame_names_mean_object_frame():
    msg = ma.contacts_to_pose_array(tripod_contacts(), header('same'))
    parsed = ma.pose_array_to_contacts(msg, **candidates_kwargs(world_frame='same',
                                                                object_frame='same'))
    assert_same_contacts(parsed, tripod_contacts())


def test_empty_pose_array_gives_no_contacts():
    assert ma.pose_array_to_contacts(PoseArray(header=header(WORLD)),
                                     **candidates_kwargs()) == []


@pytest.mark.parametrize('mutate, code', [
    (lambda m: setattr(m.header, 'frame_id', 'map'), 'unknown_frame'),
    (lambda m: setattr(m.header, 'frame_id', ''), 'unknown_frame'),
    (lambda m: setattr(m.poses[1].position, 'y', float('nan')), 'non_finite'),
    (lambda m: setattr(m.poses[2].orientation, 'w', float('inf')), 'non_finite'),
    (lambda m: setattr(m.poses[0], 'orientation', Quaternion(x=0.0, y=0.0, z=0.0, w=0.0)),
     'bad_quaternion'),
    (lambda m: setattr(m.poses[0], 'orientation', Quaternion(x=0.2, y=0.0, z=0.0, w=1.0)),
     'bad_quaternion'),
    (lambda m: m.poses.append(Pose()), 'too_many_points'),
])
def test_pose_array_rejections(mutate, code):
    msg = ma.contacts_to_pose_array(tripod_contacts(), header(WORLD), object_pose())
    mutate(msg)
    with pytest.raises(ma.RejectedInput) as caught:
        ma.pose_array_to_contacts(msg, max_points=3, **candidates_kwargs())
    assert reason(caught) == code
    if code == 'unknown_frame':
        assert "'world'" in caught.value.message and "'object'" in caught.value.message


def test_world_frame_candidates_without_object_pose_are_rejected():
    msg = ma.contacts_to_pose_array(tripod_contacts(), header(WORLD))
    with pytest.raises(ma.RejectedInput) as caught:
        ma.pose_array_to_contacts(msg, **candidates_kwargs(object_transform=None))
    assert reason(caught) == 'no_object_pose'
    parsed = ma.pose_array_to_contacts(
        ma.contacts_to_pose_array(tripod_contacts(), header(OBJECT)),
        **candidates_kwargs(object_transform=None))
    assert len(parsed) == 3


def test_overflow_in_the_transform_is_rejected_as_non_finite():
    msg = PoseArray(header=header(WORLD), poses=[pose_msg([1e308, 1e308, 1e308], [0, 0, 0, 1])])
    far = ma.Transform(np.eye(3), [-1e308, -1e308, -1e308])
    with pytest.raises(ma.RejectedInput) as caught:
        ma.pose_array_to_contacts(msg, **candidates_kwargs(object_transform=far))
    assert reason(caught) == 'non_finite'


def sphere_positions(radius, count=8):
    """Points of a sphere of the given radius [m] (as a perception bug might send them)."""
    rng = np.random.default_rng(4)
    directions = rng.normal(size=(count, 3))
    return radius * directions / np.linalg.norm(directions, axis=1, keepdims=True)


@pytest.mark.parametrize('radius', [1e154, 1e30, 2e4])
@pytest.mark.parametrize('frame', [OBJECT, WORLD])
def test_candidates_beyond_ten_kilometres_are_rejected_as_out_of_range(radius, frame):
    # Candidates on a sphere of radius 1e154 passed and crashed the search (squared
    # distances overflow); the bound is the core's, that of mesh vertices: 1e4 m.
    positions = sphere_positions(radius)
    poses = [pose_msg(p, [0.0, 0.0, 0.0, 1.0]) for p in positions]
    msg = PoseArray(header=header(frame), poses=poses)
    transform = ma.Transform(np.eye(3), [0.0, 0.0, 0.0])
    with pytest.raises(ma.RejectedInput) as caught:
        ma.pose_array_to_contacts(msg, **candidates_kwargs(object_transform=transform))
    assert reason(caught) == 'out_of_range' and 'out_of_range' in ma.REASON_CODES
    normals = -positions / radius
    cloud = ma.arrays_to_cloud(positions, normals, header(frame), datatype=PointField.FLOAT64)
    with pytest.raises(ma.RejectedInput) as caught:
        ma.cloud_to_contacts(cloud, **candidates_kwargs(object_transform=transform))
    assert reason(caught) == 'out_of_range'


def test_candidates_within_ten_kilometres_are_accepted():
    positions = sphere_positions(9.0e3)
    poses = [pose_msg(p, [0.0, 0.0, 0.0, 1.0]) for p in positions]
    contacts = ma.pose_array_to_contacts(PoseArray(header=header(OBJECT), poses=poses),
                                         **candidates_kwargs())
    np.testing.assert_allclose([c.position for c in contacts], positions)
    # A world frame far from the object is fine: the bound is on object-frame positions.
    far = ma.Transform(np.eye(3), [5e6, 0.0, 0.0])
    shifted = PoseArray(header=header(WORLD), poses=[pose_msg(p + [5e6, 0.0, 0.0],
                                                              [0.0, 0.0, 0.0, 1.0])
                                                     for p in positions])
    contacts = ma.pose_array_to_contacts(shifted, **candidates_kwargs(object_transform=far))
    np.testing.assert_allclose([c.position for c in contacts], positions, atol=1e-8)


@pytest.mark.parametrize('overrides', [{'friction': -1.0}, {'friction': float('nan')},
                                       {'model': 'sticky'}, {'torsional_friction': -0.1},
                                       {'max_points': -1}])
def test_bad_caller_parameters_are_not_message_rejections(overrides):
    msg = ma.contacts_to_pose_array(tripod_contacts(), header(OBJECT))
    with pytest.raises(InvalidInputError) as caught:
        ma.pose_array_to_contacts(msg, **candidates_kwargs(**overrides))
    assert not isinstance(caught.value, ma.RejectedInput)


# --- PointCloud2 candidates ----------------------------------------------------------------

def pcl_point_normal_cloud(positions, normals, frame_id=OBJECT, curvature=0.25):
    """
    Build a PCL PointNormal cloud by hand, padding filled with garbage.

    x, y, z at bytes 0, 4, 8; normals at 16, 20, 24; curvature at 32; point_step 48.
    """
    count = len(positions)
    data = bytearray(np.full(48 * count, 0xAB, dtype=np.uint8).tobytes())
    for index, (p, n) in enumerate(zip(positions, normals)):
        base = 48 * index
        data[base:base + 12] = np.asarray(p, dtype='<f4').tobytes()
        data[base + 16:base + 28] = np.asarray(n, dtype='<f4').tobytes()
        data[base + 32:base + 36] = np.float32(curvature).tobytes()
    fields = [PointField(name=name, offset=offset, datatype=PointField.FLOAT32, count=1)
              for name, offset in (('x', 0), ('y', 4), ('z', 8), ('normal_x', 16),
                                   ('normal_y', 20), ('normal_z', 24), ('curvature', 32))]
    return PointCloud2(header=header(frame_id), height=1, width=count, fields=fields,
                       is_bigendian=False, point_step=48, row_step=48 * count,
                       data=bytes(data), is_dense=True)


def test_hand_built_pcl_point_normal_cloud_is_parsed():
    positions = [[0.1, 0.2, 0.3], [-0.5, 0.25, 2.0]]
    normals = [[0.0, 0.0, 1.0], [0.6, 0.0, -0.8]]
    cloud = pcl_point_normal_cloud(positions, normals)
    points = ma.cloud_to_arrays(cloud)
    np.testing.assert_allclose(points.positions, positions, rtol=1e-7)
    np.testing.assert_allclose(points.normals, normals, atol=1e-7)
    assert points.dropped == 0
    contacts = ma.cloud_to_contacts(cloud, **candidates_kwargs())
    np.testing.assert_allclose(contacts[1].normal, [0.6, 0.0, -0.8], atol=1e-7)


def test_builder_writes_the_pcl_layout():
    cloud = ma.contacts_to_cloud(tripod_contacts(), header(OBJECT))
    offsets = {f.name: f.offset for f in cloud.fields}
    assert offsets == {'x': 0, 'y': 4, 'z': 8, 'normal_x': 16, 'normal_y': 20,
                       'normal_z': 24, 'curvature': 32}
    assert cloud.point_step == 48 and cloud.row_step == 144 and len(cloud.data) == 144
    assert cloud.is_dense and not cloud.is_bigendian


@pytest.mark.parametrize('datatype', [PointField.FLOAT32, PointField.FLOAT64])
@pytest.mark.parametrize('big_endian', [False, True])
@pytest.mark.parametrize('inward', [True, False])
def test_contacts_cloud_round_trip(datatype, big_endian, inward):
    contacts = tripod_contacts()
    cloud = ma.contacts_to_cloud(contacts, header(WORLD), object_transform=object_pose(),
                                 normals_inward=inward, datatype=datatype,
                                 big_endian=big_endian)
    assert cloud.is_bigendian == big_endian
    parsed = ma.cloud_to_contacts(cloud, normals_inward=inward, **candidates_kwargs())
    atol = 1e-6 if datatype == PointField.FLOAT32 else 1e-12
    for a, e in zip(parsed, contacts):
        np.testing.assert_allclose(a.position, e.position, atol=atol)
        np.testing.assert_allclose(a.normal, e.normal, atol=atol)


def test_outward_normals_are_flipped_only_when_asked():
    cloud = ma.arrays_to_cloud([[0, 0, 0]], [[0, 0, 1]], header(OBJECT), normals_inward=False)
    np.testing.assert_allclose(ma.cloud_to_arrays(cloud).normals, [[0, 0, -1]])
    np.testing.assert_allclose(ma.cloud_to_arrays(cloud, normals_inward=False).normals,
                               [[0, 0, 1]])


def test_big_endian_bytes_are_really_swapped():
    little = ma.arrays_to_cloud([[1.5, -2.0, 3.25]], [[0, 1, 0]], header(OBJECT))
    big = ma.arrays_to_cloud([[1.5, -2.0, 3.25]], [[0, 1, 0]], header(OBJECT), big_endian=True)
    assert bytes(little.data) != bytes(big.data)
    assert bytes(big.data)[:4] == struct.pack('>f', 1.5)
    np.testing.assert_array_equal(ma.cloud_to_arrays(big).positions,
                                  ma.cloud_to_arrays(little).positions)


def test_organized_cloud_with_row_padding():
    positions = np.arange(18, dtype=float).reshape(6, 3)
    normals = np.tile([0.0, 0.0, 1.0], (6, 1))
    flat = ma.arrays_to_cloud(positions, normals, header(OBJECT))
    rows = np.frombuffer(bytes(flat.data), np.uint8).reshape(2, 3 * 48)
    padded = np.hstack([rows, np.full((2, 7), 0xFF, np.uint8)])
    flat.height, flat.width, flat.row_step = 2, 3, 3 * 48 + 7
    flat.data = padded.tobytes()
    np.testing.assert_allclose(ma.cloud_to_arrays(flat).positions, positions)


def test_unaligned_offsets_and_shuffled_fields():
    point_step = 31
    offsets = {'normal_z': 1, 'x': 5, 'normal_x': 9, 'y': 13, 'z': 17, 'normal_y': 25}
    widths = {'z': 8}
    data = np.zeros(point_step * 2, np.uint8)
    values = {'x': (1.0, 4.0), 'y': (2.0, 5.0), 'z': (3.0, 6.0), 'normal_x': (0.0, 1.0),
              'normal_y': (0.0, 0.0), 'normal_z': (1.0, 0.0)}
    fields = []
    for name, offset in offsets.items():
        dtype = '<f8' if widths.get(name) == 8 else '<f4'
        fields.append(PointField(name=name, offset=offset, count=1,
                                 datatype=PointField.FLOAT64 if dtype == '<f8'
                                 else PointField.FLOAT32))
        for index in range(2):
            raw = np.frombuffer(np.array(values[name][index], dtype).tobytes(), np.uint8)
            start = index * point_step + offset
            data[start:start + raw.size] = raw
    cloud = PointCloud2(header=header(OBJECT), height=1, width=2, fields=fields[::-1],
                        point_step=point_step, row_step=point_step * 2, data=data.tobytes(),
                        is_dense=True)
    points = ma.cloud_to_arrays(cloud)
    np.testing.assert_allclose(points.positions, [[1, 2, 3], [4, 5, 6]])
    np.testing.assert_allclose(points.normals, [[0, 0, 1], [1, 0, 0]])


def test_non_dense_cloud_drops_invalid_points():
    positions = [[0, 0, 0], [np.nan, np.nan, np.nan], [1, 1, 1]]
    normals = [[0, 0, 1], [0, 0, 1], [np.nan, 0.0, 0.0]]
    cloud = ma.arrays_to_cloud(positions + [[2, 2, 2]], normals + [[1, 0, 0]], header(OBJECT))
    assert not cloud.is_dense
    points = ma.cloud_to_arrays(cloud)
    assert points.dropped == 2
    np.testing.assert_allclose(points.positions, [[0, 0, 0], [2, 2, 2]])
    cloud.is_dense = True
    with pytest.raises(ma.RejectedInput) as caught:
        ma.cloud_to_arrays(cloud)
    assert reason(caught) == 'non_finite' and 'point 1' in caught.value.message


def test_empty_cloud_gives_no_points():
    cloud = ma.arrays_to_cloud(np.zeros((0, 3)), np.zeros((0, 3)), header(OBJECT))
    assert ma.cloud_to_contacts(cloud, **candidates_kwargs()) == []
    cloud.height = 0
    assert ma.cloud_to_arrays(cloud).positions.shape == (0, 3)


def test_slightly_non_unit_normals_are_renormalized():
    cloud = ma.arrays_to_cloud([[0, 0, 0]], [[0, 0, 1.0005]], header(OBJECT))
    np.testing.assert_allclose(ma.cloud_to_arrays(cloud).normals, [[0, 0, 1]], atol=1e-7)


def _cloud():
    return ma.contacts_to_cloud(tripod_contacts(), header(OBJECT))


def _set_field(cloud, field_name, **changes):
    for field in cloud.fields:
        if field.name == field_name:
            for key, value in changes.items():
                setattr(field, key, value)
    return cloud


def _with_data(cloud, data):
    cloud.data = data
    return cloud


def _with_normal(value):
    cloud = ma.arrays_to_cloud([[0, 0, 0], [1, 0, 0]], [[0, 0, 1], value], header(OBJECT),
                               datatype=PointField.FLOAT64)
    cloud.is_dense = True
    return cloud


@pytest.mark.parametrize('make, code', [
    (lambda: _with_normal([0.0, 0.0, 0.0]), 'zero_normal'),
    (lambda: _with_normal([0.0, 0.0, 1.01]), 'non_unit_normal'),
    (lambda: _with_normal([0.0, 0.0, 0.5]), 'non_unit_normal'),
    (lambda: _with_normal([0.0, 0.0, 1e300]), 'non_unit_normal'),
    (lambda: _with_normal([0.0, np.inf, 0.0]), 'non_finite'),
    (lambda: PointCloud2(header=header(OBJECT), height=1, width=0), 'cloud_missing_field'),
    (lambda: _set_field(_cloud(), 'normal_y', name='ny'), 'cloud_missing_field'),
    (lambda: _set_field(_cloud(), 'z', datatype=PointField.INT32), 'cloud_field_type'),
    (lambda: _set_field(_cloud(), 'x', datatype=PointField.FLOAT64), 'cloud_bad_layout'),
    (lambda: _set_field(_cloud(), 'normal_x', offset=8), 'cloud_bad_layout'),
    (lambda: _set_field(_cloud(), 'x', count=0), 'cloud_field_type'),
    (lambda: _set_field(_cloud(), 'curvature', name='x'), 'cloud_field_type'),
    (lambda: _set_field(_cloud(), 'normal_z', offset=46), 'cloud_bad_layout'),
    (lambda: _set_field(_cloud(), 'normal_z', count=7), 'cloud_bad_layout'),
    (lambda: setattr_and_return(_cloud(), point_step=20, row_step=60, data=b'\0' * 60),
     'cloud_bad_layout'),
    (lambda: setattr_and_return(_cloud(), row_step=100), 'cloud_bad_layout'),
    (lambda: _with_data(_cloud(), bytes(_cloud().data)[:-1]), 'cloud_truncated'),
    (lambda: _with_data(_cloud(), b''), 'cloud_truncated'),
    (lambda: _with_data(_cloud(), bytes(_cloud().data) + b'\0'), 'cloud_bad_layout'),
    (lambda: setattr_and_return(_cloud(), height=2), 'cloud_truncated'),
    (lambda: setattr_and_return(_cloud(), width=1000, row_step=48000), 'too_many_points'),
    (lambda: setattr_and_return(_cloud(), height=2 ** 31, width=2 ** 31), 'too_many_points'),
])
def test_cloud_rejections(make, code):
    with pytest.raises(ma.RejectedInput) as caught:
        ma.cloud_to_arrays(make(), max_points=100)
    assert reason(caught) == code


def setattr_and_return(cloud, **changes):
    """Set attributes of a message and return it."""
    for key, value in changes.items():
        setattr(cloud, key, value)
    return cloud


def test_cloud_frame_rejections():
    cloud = _cloud()
    cloud.header.frame_id = 'camera'
    with pytest.raises(ma.RejectedInput) as caught:
        ma.cloud_to_contacts(cloud, **candidates_kwargs())
    assert reason(caught) == 'unknown_frame'
    assert "'world'" in caught.value.message and "'object'" in caught.value.message
    cloud.header.frame_id = WORLD
    with pytest.raises(ma.RejectedInput) as caught:
        ma.cloud_to_contacts(cloud, **candidates_kwargs(object_transform=None))
    assert reason(caught) == 'no_object_pose'


def test_every_reason_code_is_exercised_by_this_module():
    source = open(__file__).read()
    for code in ma.REASON_CODES:
        assert f"'{code}'" in source, code


# --- outputs -------------------------------------------------------------------------------

def ranked(contacts, score, force_closure=True, volume=1e-6):
    """Return a duck-typed RankedGrasp."""
    grasp = Grasp(contacts)
    quality = SimpleNamespace(force_closure=force_closure, epsilon=score, volume=volume,
                              weakest_direction=np.zeros(6))
    return SimpleNamespace(contact_indices=(0, 1, 2), grasp=grasp, quality=quality, score=score)


def two_ranked():
    """Two ranked grasps, best first."""
    contacts = tripod_contacts()
    return [ranked(contacts, 0.3), ranked(contacts[::-1], 0.1, volume=2e-6)]


def test_ranked_grasps_to_pose_array_applies_the_object_pose():
    grasps = two_ranked()
    frames = [(np.eye(3), [0.0, 0.0, 0.1]), ma.Transform(rotation_about([0, 0, 1], 0.5),
                                                         [0.1, 0.0, 0.0])]
    msg = ma.ranked_grasps_to_pose_array(grasps, frames, header(WORLD), object_pose())
    assert msg.header.frame_id == WORLD and len(msg.poses) == 2
    second = ma.pose_to_transform(msg.poses[1])
    expected = object_pose() @ ma.as_transform(frames[1])
    np.testing.assert_allclose(second.rotation, expected.rotation, atol=1e-12)
    np.testing.assert_allclose(second.translation, expected.translation, atol=1e-12)
    with pytest.raises(ValueError):
        ma.ranked_grasps_to_pose_array(grasps, frames[:1], header(WORLD))
    assert ma.ranked_grasps_to_pose_array([], [], header(WORLD)).poses == []


def test_grasp_contacts_pose_array_lists_fingers_per_grasp_in_order():
    grasps = two_ranked()
    msg = ma.grasp_contacts_to_pose_array(grasps, header(WORLD), object_pose())
    assert len(msg.poses) == 6
    parsed = ma.pose_array_to_contacts(msg, **candidates_kwargs())
    assert_same_contacts(parsed[:3], list(grasps[0].grasp.contacts))
    assert_same_contacts(parsed[3:], list(grasps[1].grasp.contacts))


def test_scores_multiarray_round_trip_and_layout():
    grasps = two_ranked()
    msg = ma.scores_to_multiarray(grasps, [4.5, 7.0], extra_columns={'p_force_closure':
                                                                     [0.9, 0.5]})
    rows, cols = msg.layout.dim
    assert (rows.label, rows.size, rows.stride) == ('grasps', 2, 12)
    assert cols.label == 'score,epsilon,volume,force_closure,max_contact_force,p_force_closure'
    assert (cols.size, cols.stride) == (6, 6) and msg.layout.data_offset == 0
    table = ma.multiarray_to_scores(msg)
    np.testing.assert_allclose(table.score, [0.3, 0.1])
    np.testing.assert_allclose(table.volume, [1e-6, 2e-6])
    np.testing.assert_array_equal(table.force_closure, [True, True])
    np.testing.assert_allclose(table.max_contact_force, [4.5, 7.0])
    np.testing.assert_allclose(table.column('p_force_closure'), [0.9, 0.5])
    np.testing.assert_allclose(table.values[1], [0.1, 0.1, 2e-6, 1.0, 7.0, 0.5])


def test_empty_scores_round_trip():
    msg = ma.scores_to_multiarray([], [])
    assert msg.layout.dim[0].size == 0 and msg.layout.dim[0].stride == 0
    assert ma.multiarray_to_scores(msg).values.shape == (0, 5)


def test_scores_refuse_non_finite_and_mismatched_input():
    with pytest.raises(ValueError):
        ma.scores_to_multiarray(two_ranked(), [1.0, np.nan])
    with pytest.raises(ValueError):
        ma.scores_to_multiarray(two_ranked(), [1.0])
    with pytest.raises(ValueError):
        ma.scores_to_multiarray(two_ranked(), [1.0, 2.0], extra_columns={'a,b': [1, 2]})


def test_table_parser_honours_data_offset():
    msg = ma.contact_wrenches_to_multiarray(np.arange(12.0).reshape(2, 6))
    msg.layout.data_offset = 2
    msg.data = [99.0, 98.0] + list(msg.data)
    np.testing.assert_allclose(ma.multiarray_to_contact_wrenches(msg),
                               np.arange(12.0).reshape(2, 6))


def _scores_msg():
    return ma.scores_to_multiarray(two_ranked(), [1.0, 2.0])


def _changed(msg, index, **changes):
    for key, value in changes.items():
        setattr(msg.layout.dim[index], key, value)
    return msg


@pytest.mark.parametrize('make, code', [
    (lambda: _changed(_scores_msg(), 0, label='rows'), 'bad_layout'),
    (lambda: _changed(_scores_msg(), 1, label='epsilon,score,volume,force_closure,x'),
     'bad_layout'),
    (lambda: _changed(_scores_msg(), 1, label='score,epsilon'), 'bad_layout'),
    (lambda: _changed(_scores_msg(), 0, stride=5), 'bad_layout'),
    (lambda: _changed(_scores_msg(), 1, stride=1), 'bad_layout'),
    (lambda: _changed(_scores_msg(), 0, size=3), 'bad_layout'),
    (lambda: Float64MultiArray(), 'bad_layout'),
    (lambda: setattr_and_return(_scores_msg(), data=[0.0] * 10 + [np.nan]), 'bad_layout'),
    (lambda: setattr_and_return(_scores_msg(), data=[0.0] * 9 + [np.inf]), 'non_finite'),
    (lambda: _changed(_changed(_scores_msg(), 0, size=200, stride=1000), 1, size=5),
     'too_many_points'),
])
def test_scores_parser_rejections(make, code):
    with pytest.raises(ma.RejectedInput) as caught:
        ma.multiarray_to_scores(make(), max_rows=100)
    assert reason(caught) == code


def test_force_solution_to_wrenches_in_world_frame():
    contacts = tripod_contacts(ContactModel.SOFT_FINGER, 0.5, 0.01)
    grasp = Grasp(contacts)
    forces = np.array([[1.0, 0.0, 2.0], [0.0, -1.0, 0.5], [3.0, 1.0, 0.0]])
    solution = SimpleNamespace(status='optimal', world_forces=forces,
                               torsion=np.array([0.01, -0.02, 0.0]))
    wrenches = ma.force_solution_to_wrenches(solution, grasp, object_pose())
    rotation = object_pose().rotation
    np.testing.assert_allclose(wrenches[:, :3], forces @ rotation.T, atol=1e-12)
    np.testing.assert_allclose(wrenches[1, 3:], -0.02 * rotation @ contacts[1].normal,
                               atol=1e-12)
    np.testing.assert_allclose(wrenches[2, 3:], 0.0)
    msg = ma.contact_wrenches_to_multiarray(wrenches)
    rows, cols = msg.layout.dim
    assert (rows.label, rows.size, rows.stride) == ('contacts', 3, 18)
    assert (cols.label, cols.size, cols.stride) == ('fx,fy,fz,tx,ty,tz', 6, 6)
    np.testing.assert_allclose(ma.multiarray_to_contact_wrenches(msg), wrenches)
    assert ma.max_contact_force(solution) == pytest.approx(np.sqrt(10.0))
    bad = SimpleNamespace(world_forces=forces[:2], torsion=np.zeros(2))
    with pytest.raises(ValueError):
        ma.force_solution_to_wrenches(bad, grasp)


def test_wrench_parser_refuses_score_tables():
    with pytest.raises(ma.RejectedInput) as caught:
        ma.multiarray_to_contact_wrenches(_scores_msg())
    assert reason(caught) == 'bad_layout'
    msg = ma.table_to_multiarray(np.zeros((1, 6)), 'contacts', ['a', 'b', 'c', 'd', 'e', 'f'])
    with pytest.raises(ma.RejectedInput):
        ma.multiarray_to_contact_wrenches(msg)
    with pytest.raises(ValueError):
        ma.contact_wrenches_to_multiarray(np.zeros((2, 5)))


# --- markers and diagnostics ---------------------------------------------------------------

def test_markers_delete_all_first_and_colour_by_rank():
    grasps = two_ranked()
    frictionless = ranked([Contact(c.position, c.normal, 0.0, 'frictionless')
                           for c in tripod_contacts()], 0.05)
    grasps.append(frictionless)
    forces = np.array([[0, 0, 1.0], [0, 1.0, 0], [1.0, 0, 0]])
    array = ma.grasp_markers(grasps, header(WORLD), object_transform=object_pose(),
                             contact_forces=forces)
    markers = array.markers
    assert markers[0].action == Marker.DELETEALL
    by_ns = {}
    for marker in markers[1:]:
        assert marker.action == Marker.ADD and marker.header.frame_id == WORLD
        assert marker.pose.orientation.w == 1.0
        by_ns.setdefault(marker.ns, []).append(marker)
    assert set(by_ns) == set(ma.MARKER_NAMESPACES)
    for namespace, items in by_ns.items():
        assert len({m.id for m in items}) == len(items), namespace
    spheres = by_ns['contacts']
    assert [m.type for m in spheres] == [Marker.SPHERE_LIST] * 3
    assert spheres[0].color.g == 1.0 and spheres[0].color.r == 0.0
    assert spheres[-1].color.r == 1.0 and spheres[-1].color.g == 0.0
    first = spheres[0].points[0]
    np.testing.assert_allclose([first.x, first.y, first.z],
                               object_pose().apply(grasps[0].grasp.contacts[0].position))
    cones = by_ns['cones']
    assert len(cones) == 9
    assert [m.type for m in cones[:6]] == [Marker.TRIANGLE_LIST] * 6
    assert [m.type for m in cones[6:]] == [Marker.LINE_LIST] * 3
    assert len(cones[0].points) % 3 == 0
    arrows = by_ns['forces']
    assert len(arrows) == 3 and all(m.type == Marker.ARROW for m in arrows)
    end = arrows[0].points[1]
    np.testing.assert_allclose([end.x, end.y, end.z], [first.x, first.y, first.z])
    start = arrows[0].points[0]
    np.testing.assert_allclose([start.x, start.y, start.z],
                               np.array([first.x, first.y, first.z]) - 0.01 * forces[0])
    assert by_ns['labels'][0].text.startswith('#1 ')


def test_markers_of_no_grasps_only_delete():
    markers = ma.grasp_markers([], header(WORLD)).markers
    assert len(markers) == 1 and markers[0].action == Marker.DELETEALL


def test_cone_triangles_open_outward_with_friction_angle():
    contact = tripod_contacts(friction=0.7)[0]
    triangles = ma.cone_triangles(contact.position, contact.rotation, 0.7, 0.03, 8)
    assert triangles.shape == (48, 3)
    rim = triangles[1::3][:8] - contact.position
    along = rim @ contact.normal
    np.testing.assert_allclose(along, -0.03)
    radial = np.linalg.norm(rim - np.outer(along, contact.normal), axis=1)
    np.testing.assert_allclose(radial, 0.7 * 0.03)


def test_cone_markers_are_the_cone_triangles_point_for_point():
    # The cone markers repeat one Point message per distinct vertex: the values and their
    # order must be those of cone_triangles.
    grasps = two_ranked()
    array = ma.grasp_markers(grasps, header(WORLD), object_transform=object_pose())
    cones = [m for m in array.markers if m.ns == 'cones']
    transform = object_pose()
    contacts = [c for g in grasps for c in g.grasp.contacts]
    assert len(cones) == len(contacts)
    for cone, contact in zip(cones, contacts):
        expected = ma.cone_triangles(transform.apply(contact.position[None])[0],
                                     transform.rotation @ contact.rotation, contact.friction,
                                     0.03, 12)
        points = np.array([[p.x, p.y, p.z] for p in cone.points])
        np.testing.assert_array_equal(points, expected)


def test_diagnostic_array_from_dicts():
    msg = ma.diagnostic_array([
        {'name': 'grasp_planner: inputs', 'level': 'warn', 'message': 'rejections',
         'values': {'non_finite': 3, 'rate': 1.23456789, 'synced': True}},
        {'name': 'grasp_planner: planning', 'level': 2},
    ], header('', 5))
    first, second = msg.status
    assert first.level == DiagnosticStatus.WARN and second.level == DiagnosticStatus.ERROR
    assert [(kv.key, kv.value) for kv in first.values] == [
        ('non_finite', '3'), ('rate', '1.23457'), ('synced', 'true')]
    assert msg.header.stamp.sec == 5
    single = ma.diagnostic_array({'name': 'x'}, header(''))
    assert single.status[0].level == DiagnosticStatus.OK
    with pytest.raises(ValueError):
        ma.diagnostic_status({'name': 'x', 'level': 'fine'})
    with pytest.raises(ValueError):
        ma.diagnostic_status({'level': 'ok'})


# --- wrench input --------------------------------------------------------------------------

def test_wrench_stamped_in_world_frame_is_rotated_to_object_frame():
    msg = WrenchStamped(header=header(WORLD))
    msg.wrench.force.z = -9.81
    msg.wrench.torque.x = 0.5
    wrench = ma.wrench_stamped_to_array(msg, world_frame=WORLD, object_frame=OBJECT,
                                        object_transform=object_pose())
    rotation = object_pose().rotation
    np.testing.assert_allclose(wrench[:3], rotation.T @ [0, 0, -9.81], atol=1e-12)
    np.testing.assert_allclose(wrench[3:], rotation.T @ [0.5, 0, 0], atol=1e-12)
    msg.header.frame_id = OBJECT
    np.testing.assert_allclose(
        ma.wrench_stamped_to_array(msg, world_frame=WORLD, object_frame=OBJECT,
                                   object_transform=None), [0, 0, -9.81, 0.5, 0, 0])


def test_wrench_rejections():
    msg = WrenchStamped(header=header(OBJECT))
    msg.wrench.torque.y = float('nan')
    with pytest.raises(ma.RejectedInput) as caught:
        ma.wrench_stamped_to_array(msg, world_frame=WORLD, object_frame=OBJECT,
                                   object_transform=None)
    assert reason(caught) == 'non_finite'
    msg.header.frame_id = 'base'
    with pytest.raises(ma.RejectedInput) as caught:
        ma.wrench_stamped_to_array(msg, world_frame=WORLD, object_frame=OBJECT,
                                   object_transform=None)
    assert reason(caught) == 'unknown_frame'


# --- time synchronization ------------------------------------------------------------------

MS = 1_000_000


def test_sync_pairs_candidates_with_the_nearest_pose_within_slop():
    sync = ma.ApproximateSync(slop_ns=10 * MS, queue_size=4)
    assert sync.add_pose(100 * MS, 'p100') is None
    assert sync.add_pose(130 * MS, 'p130') is None
    pair = sync.add_candidates(127 * MS, 'c127')
    assert (pair.pose, pair.candidates, pair.offset_ns) == ('p130', 'c127', -3 * MS)
    assert sync.latest() == pair
    assert sync.add_pose(128 * MS, 'p128') is None  # already paired: no second pair
    assert sync.latest().pose == 'p128'  # but the plan-now pair uses the nearest pose


def test_sync_waits_for_a_late_pose():
    sync = ma.ApproximateSync(slop_ns=5 * MS)
    sync.add_pose(0, 'p0')
    assert sync.add_candidates(50 * MS, 'c50') is None
    assert sync.latest() is None
    assert sync.add_pose(40 * MS, 'p40') is None  # too early
    pair = sync.add_pose(54 * MS, 'p54')
    assert (pair.pose_stamp_ns, pair.candidates_stamp_ns) == (54 * MS, 50 * MS)
    assert sync.add_pose(51 * MS, 'p51') is None


def test_sync_slop_bounds_are_inclusive_and_tunable():
    sync = ma.ApproximateSync(slop_ns=0)
    sync.add_pose(7, 'p')
    assert sync.add_candidates(7, 'c').pose == 'p'
    assert sync.add_candidates(8, 'c8') is None
    sync.set_slop(1)
    assert sync.slop_ns == 1 and sync.latest().candidates == 'c8'
    sync.reset()
    assert sync.latest() is None


def test_sync_memory_is_bounded():
    sync = ma.ApproximateSync(slop_ns=10 ** 12, queue_size=3)
    for stamp in range(1000):
        sync.add_pose(stamp, stamp)
    assert len(sync._poses) == 3
    assert sync.add_candidates(0, 'c').pose == 997


@pytest.mark.parametrize('kwargs', [{'slop_ns': -1}, {'slop_ns': 0.5}, {'slop_ns': True},
                                    {'slop_ns': 1, 'queue_size': 0}])
def test_sync_refuses_bad_settings(kwargs):
    with pytest.raises(ValueError):
        ma.ApproximateSync(**kwargs)


def test_stamp_and_seconds_conversions():
    assert ma.stamp_to_ns(Time(sec=3, nanosec=25)) == 3_000_000_025
    assert ma.seconds_to_ns(0.05) == 50 * MS
    with pytest.raises(ValueError):
        ma.seconds_to_ns(-1.0)


# --- purity --------------------------------------------------------------------------------

def test_adapters_do_not_import_rclpy_node():
    import subprocess
    import sys
    code = ('import sys, msg_adapters; '
            'print(any(m == "rclpy.node" or m.startswith("rclpy.node") for m in sys.modules))')
    output = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            check=True).stdout.strip()
    assert output == 'False'


def test_contacts_from_arrays():
    np.testing.assert_allclose(
        ma.contacts_from_arrays(np.zeros((1, 3)), np.array([[0, 0, 2.0]]), None, 0.5,
                                'hard_finger', 0.0)[0].normal, [0, 0, 1])
    with pytest.raises(ma.RejectedInput) as caught:
        ma.contacts_from_arrays(np.zeros((1, 3)), np.zeros((1, 3)), None, 0.5, 'hard_finger',
                                0.0)
    assert reason(caught) == 'invalid_contact'


# --- with the real core results ------------------------------------------------------------

def test_outputs_accept_real_core_results():
    import grasp_planner.core as core
    if not hasattr(core, 'optimize_forces'):  # the core exports it once it lands
        pytest.skip('grasp_planner.core.optimize_forces is not available yet')
    grasp = Grasp(tripod_contacts(friction=0.8))
    quality = core.evaluate_grasp(grasp)
    best = SimpleNamespace(contact_indices=(0, 1, 2), grasp=grasp, quality=quality,
                           score=quality.epsilon)
    solution = core.optimize_forces(grasp, np.array([0.0, 0.0, 9.81, 0.0, 0.0, 0.0]))
    wrenches = ma.force_solution_to_wrenches(solution, grasp, object_pose())
    net = object_pose().rotation.T @ wrenches[:, :3].sum(axis=0)
    np.testing.assert_allclose(net, [0.0, 0.0, 9.81], atol=1e-4)
    scores = ma.multiarray_to_scores(ma.scores_to_multiarray(
        [best], [ma.max_contact_force(solution)]))
    assert scores.force_closure[0] == bool(quality.force_closure)
    assert scores.max_contact_force[0] == pytest.approx(ma.max_contact_force(solution))


# --- shape_msgs/Mesh -----------------------------------------------------------------------

def unit_cube():
    """Return the vertices and outward-wound triangles of a unit cube at the origin."""
    vertices = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float)
    faces = [[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
             [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]]
    return vertices, np.array(faces)


def test_mesh_round_trip_and_rejections():
    vertices, faces = unit_cube()
    msg = ma.arrays_to_mesh(vertices, faces)
    parsed_vertices, parsed_faces = ma.mesh_to_arrays(msg)
    np.testing.assert_array_equal(parsed_vertices, vertices)
    np.testing.assert_array_equal(parsed_faces, faces)
    with pytest.raises(ma.RejectedInput) as caught:
        ma.mesh_to_arrays(msg, max_faces=11)
    assert reason(caught) == 'too_many_points'
    with pytest.raises(ma.RejectedInput) as caught:
        ma.mesh_to_arrays(ma.arrays_to_mesh(vertices, np.zeros((0, 3), int)))
    assert reason(caught) == 'invalid_mesh'
    msg.triangles[3].vertex_indices = [0, 1, 8]
    with pytest.raises(ma.RejectedInput) as caught:
        ma.mesh_to_arrays(msg)
    assert reason(caught) == 'invalid_mesh' and '[0, 7]' in caught.value.message
    msg = ma.arrays_to_mesh(vertices, faces)
    msg.vertices[2].y = float('nan')
    with pytest.raises(ma.RejectedInput) as caught:
        ma.mesh_to_arrays(msg)
    assert reason(caught) == 'non_finite'


def test_hand_markers_are_the_two_fingers_at_the_aperture_and_the_palm_behind():
    # TCP frame: y the closing line, z the approach; the finger boxes stand from the palm face
    # (z = -tcp_offset) to the fingertips (z = pad_depth / 2), their inner faces at +-aperture/2,
    # and the palm box is behind the palm face.
    hand = ParallelJaw()
    turn = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # 90 deg about z
    origin, aperture = np.array([0.1, 0.0, 0.2]), 0.05
    markers = hand_markers(hand, turn, origin, aperture, Header(frame_id='world'))
    assert [m.id for m in markers] == [0, 1, 2]
    assert all(m.type == Marker.CUBE and m.header.frame_id == 'world' for m in markers)
    half, t = aperture / 2, hand.pad_thickness
    z_palm, z_tip = -hand.tcp_offset, hand.pad_depth / 2
    expected = [  # (centre, size) in the TCP frame
        ([0.0, -half - t / 2, (z_palm + z_tip) / 2], [hand.pad_width, t, z_tip - z_palm]),
        ([0.0, half + t / 2, (z_palm + z_tip) / 2], [hand.pad_width, t, z_tip - z_palm]),
        ([0.0, 0.0, z_palm - hand.palm_height / 2],
         [hand.palm_width, hand.palm_length, hand.palm_height])]
    for marker, (centre, size) in zip(markers, expected):
        position = marker.pose.position
        np.testing.assert_allclose([position.x, position.y, position.z],
                                   turn @ np.array(centre) + origin, atol=1e-12)
        q = marker.pose.orientation
        np.testing.assert_allclose(ma.quaternion_to_matrix([q.x, q.y, q.z, q.w]), turn,
                                   atol=1e-12)
        np.testing.assert_allclose([marker.scale.x, marker.scale.y, marker.scale.z], size,
                                   atol=1e-12)


def test_the_parsers_default_contact_parameters_are_the_nodes():
    # A caller that leaves friction, model and torsion out gets the node's defaults.
    defaults = from_values({})
    kwargs = {'world_frame': WORLD, 'object_frame': OBJECT, 'object_transform': object_pose()}
    contacts = tripod_contacts()
    parsed = [ma.pose_array_to_contacts(ma.contacts_to_pose_array(contacts, header(OBJECT)),
                                        **kwargs),
              ma.cloud_to_contacts(ma.contacts_to_cloud(contacts, header(OBJECT)), **kwargs)]
    for candidates in parsed:
        assert len(candidates) == 3
        for contact in candidates:
            assert contact.friction == defaults.friction_coefficient
            assert contact.model is ContactModel(defaults.contact_model)
            assert contact.torsional_friction == defaults.torsional_friction
