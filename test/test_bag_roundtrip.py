"""Every softfd message type survives a rosbag2 bag (format 9, mcap and sqlite3) unchanged.

The types are registered at run time from the installed .msg files
(softfd_identify.bag_types), the same definitions the nodes are built from.
"""


import pytest
import yaml
from rosbags.rosbag2 import Reader, StoragePlugin, Writer

import msg_samples
from softfd_identify.bag_types import load_definitions, make_typestore, msg_directory

SEED = 7
PER_TOPIC = 3


@pytest.mark.parametrize('storage, identifier', [(StoragePlugin.MCAP, 'mcap'),
                                                 (StoragePlugin.SQLITE3, 'sqlite3')])
def test_every_message_type_round_trips_through_a_bag(tmp_path, storage, identifier):
    store = make_typestore()
    typenames = list(load_definitions())
    written = {}
    bag = tmp_path / 'bag'
    with Writer(bag, version=9, storage_plugin=storage) as writer:
        for name in typenames:
            connection = writer.add_connection('/bag/' + name.rsplit('/', 1)[1], name, typestore=store)
            rng = msg_samples.rng_for(SEED, name)
            for k in range(PER_TOPIC):
                values = msg_samples.sample(store, name, rng)
                written.setdefault(name, []).append(values)
                data = store.serialize_cdr(msg_samples.to_rosbags(store, name, values), name)
                writer.write(connection, 1_000_000_000 + 1000 * k, data)

    metadata = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert metadata['version'] == 9
    assert metadata['storage_identifier'] == identifier
    assert metadata['message_count'] == PER_TOPIC * len(typenames)

    read = {}
    with Reader(bag) as reader:
        assert sorted(c.msgtype for c in reader.connections) == sorted(typenames)
        for connection, timestamp, raw in reader.messages():
            msg = store.deserialize_cdr(raw, connection.msgtype)
            read.setdefault(connection.msgtype, []).append(
                (timestamp, msg_samples.from_rosbags(store, connection.msgtype, msg)))

    for name in typenames:
        stamps = [t for t, _ in read[name]]
        assert stamps == [1_000_000_000 + 1000 * k for k in range(PER_TOPIC)]
        for k, (_, values) in enumerate(read[name]):
            difference = msg_samples.first_difference(written[name][k], values)
            assert difference is None, f'{name} #{k} changed in the {identifier} bag: {difference}'


def test_typestore_follows_the_msg_files(tmp_path):
    """A field added to a .msg file appears in the type store: the definitions are read, not copied."""
    source = msg_directory()
    for path in source.glob('*.msg'):
        (tmp_path / path.name).write_text(path.read_text())
    command = tmp_path / 'ActuatorCommand.msg'
    command.write_text(command.read_text() + '\nfloat64 extra_field_for_test\n')
    store = make_typestore(tmp_path)
    fields = [name for name, _ in store.fielddefs['softfd_msgs/msg/ActuatorCommand'][1]]
    assert fields == ['header', 'u', 'extra_field_for_test']


def test_malformed_definition_is_reported_with_its_type(tmp_path):
    (tmp_path / 'Broken.msg').write_text('float64[3 u\n')
    with pytest.raises(ValueError, match='softfd_msgs/msg/Broken'):
        make_typestore(tmp_path)


def test_missing_definitions_are_reported(tmp_path):
    with pytest.raises(FileNotFoundError, match='no .msg files'):
        make_typestore(tmp_path)
