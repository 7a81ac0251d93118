"""The fast MCAP writer against mcap's own: the same calls give the same bytes."""

import io
import random

from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer
import pytest

from ergorow_ros.bag.mcap_writer import ChunkWriter


def _fill(writer) -> list[tuple[int, int, bytes]]:
    """Metadata between chunks, two channels, out-of-order log times, an explicit flush."""
    writer.start(profile='ros2', library='test')
    writer.add_metadata('rosbag2', {'serialized_metadata': 'first'})
    schema = writer.register_schema('pkg/msg/T', 'ros2msg', b'int32 x')
    a = writer.register_channel('/a', 'cdr', schema, {'offered_qos_profiles': ''})
    b = writer.register_channel('/b', 'cdr', schema, {})
    rnd = random.Random(7)
    sent = []
    for k in range(6000):
        channel, log_time = (a if k % 3 else b), 1_000 + 7 * k - k % 5
        data = bytes(rnd.randrange(256) for _ in range(rnd.randrange(1, 90)))
        writer.add_message(channel, log_time, data, log_time + 1)
        sent.append((channel, log_time, data))
        if k == 2500:
            writer.flush()
        if k == 4000:
            writer.add_metadata('between', {'x': 'y'})
    writer.add_metadata('rosbag2', {'serialized_metadata': 'last'})
    writer.finish()
    return sent


@pytest.mark.parametrize('compression', [CompressionType.NONE, CompressionType.ZSTD,
                                         CompressionType.LZ4])
def test_chunk_writer_writes_what_mcap_writes(compression):
    theirs, ours = io.BytesIO(), io.BytesIO()
    _fill(Writer(theirs, chunk_size=64 * 1024, compression=compression))
    sent = _fill(ChunkWriter(ours, 64 * 1024, compression))
    assert ours.getvalue() == theirs.getvalue()
    ours.seek(0)
    reader = make_reader(ours, validate_crcs=True)
    summary = reader.get_summary()
    assert summary.statistics.message_count == len(sent) and len(summary.chunk_indexes) > 3
    got = [(c.id, m.log_time, m.data) for _, c, m in reader.iter_messages(log_time_order=False)]
    assert got == sent
