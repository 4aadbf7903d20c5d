"""Decode every message of an MCAP file with the standard readers (mcap and
mcap-protobuf-support), as a viewer would, and print a JSON summary: per topic, the
message count, the schema name and the last message as a dict; plus the metadata names
and attachment names. Chunk and data-section CRCs are checked. Exit 1 with a message if
any message fails to decode or a CRC does not match.

usage: python3 decode_mcap.py FILE.mcap [seeking|streaming]
  seeking (default): the reader that uses the summary's index (falling back to a linear read
  when there is none); streaming: the reader that reads the file front to back.
"""
import json
import sys

from google.protobuf.json_format import MessageToDict
from mcap.reader import NonSeekingReader, SeekingReader
from mcap_protobuf.decoder import DecoderFactory


def main(path: str, mode: str) -> int:
    readers = {"seeking": SeekingReader, "streaming": NonSeekingReader}
    topics = {}
    with open(path, "rb") as f:

        def reader():  # a fresh one per pass: a stream is read once
            f.seek(0)
            return readers[mode](f, validate_crcs=True, decoder_factories=[DecoderFactory()])

        for schema, channel, message, decoded in reader().iter_decoded_messages():
            entry = topics.setdefault(channel.topic, {"count": 0, "schema": schema.name if schema else None})
            entry["count"] += 1
            entry["last"] = MessageToDict(decoded, preserving_proto_field_name=True)
        metadata = [m.name for m in reader().iter_metadata()]
        attachments = [a.name for a in reader().iter_attachments()]
    json.dump({"topics": topics, "metadata": metadata, "attachments": attachments}, sys.stdout)
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main(sys.argv[1], sys.argv[2] if len(sys.argv) > 2 else "seeking"))
    except Exception as e:  # a decode failure is the test's finding, not a crash
        print(f"decode failed: {type(e).__name__}: {e}", file=sys.stderr)
        sys.exit(1)
