"""Reads a clothbench MCAP file with the Python `mcap` package and decodes
every message with its own schema (protobuf via mcap-protobuf-support, JSON
checked against its declared JSON schema's properties). Prints one JSON line:
topic -> message count, plus metadata and attachment names. Exit 1 on error."""
import json
import sys

from mcap.decoder import DecoderFactory as BaseFactory
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory as ProtobufFactory


class JsonFactory(BaseFactory):
    def decoder_for(self, message_encoding, schema):
        if message_encoding != "json" or schema is None or schema.encoding != "jsonschema":
            return None
        props = json.loads(schema.data)["properties"]

        def decode(data):
            obj = json.loads(data)
            missing = [k for k in props if k not in obj]
            if missing:
                raise ValueError(f"message lacks {missing}")
            return obj

        return decode


def main(path):
    counts = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[ProtobufFactory(), JsonFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if schema.name == "foxglove.PointCloud":
                assert len(decoded.data) == decoded.point_stride * (len(decoded.data) // max(decoded.point_stride, 1))
        meta = [m.name for m in reader.iter_metadata()]
        attachments = [a.name for a in reader.iter_attachments()]
    print(json.dumps({"topics": counts, "metadata": meta, "attachments": attachments}))


if __name__ == "__main__":
    main(sys.argv[1])
