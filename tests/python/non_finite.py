"""Read an MCAP log with the standard readers, seeking and streaming, decode every message,
and look in every number of every message for NaN or infinity. Prints a JSON summary
(messages per reader, and the first non-finite value found as topic, step and field, or
null); exit 1 if a reader fails.

usage: python3 non_finite.py FILE.mcap
"""
import json
import math
import sys

from mcap.reader import NonSeekingReader, SeekingReader
from mcap_protobuf.decoder import DecoderFactory


def first_non_finite(message, path=""):
    """The dotted path and value of the first float in `message` that is not finite."""
    for field, value in message.ListFields():
        name = f"{path}{field.name}"
        # protobuf 5.x and later say `is_repeated`, earlier ones only `label`
        repeated = getattr(field, "is_repeated", None)
        if repeated is None:
            repeated = field.label == field.LABEL_REPEATED
        values = value if repeated else [value]
        for i, v in enumerate(values):
            if isinstance(v, float) and not math.isfinite(v):
                return f"{name}[{i}]" if repeated else name, v
            if hasattr(v, "ListFields"):
                found = first_non_finite(v, f"{name}.")
                if found:
                    return found
    return None


def scan(reader):
    count, found = 0, None
    for _schema, channel, _message, decoded in reader.iter_decoded_messages():
        count += 1
        if found is None:
            bad = first_non_finite(decoded)
            if bad:
                step = getattr(decoded, "step", None)
                found = {"topic": channel.topic, "step": step, "field": bad[0], "value": str(bad[1])}
    return count, found


def main(path: str) -> int:
    out = {}
    with open(path, "rb") as f:
        out["seeking"], out["non_finite"] = scan(SeekingReader(f, decoder_factories=[DecoderFactory()]))
    with open(path, "rb") as f:
        out["streaming"], _ = scan(NonSeekingReader(f, decoder_factories=[DecoderFactory()]))
    json.dump(out, sys.stdout)
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main(sys.argv[1]))
    except Exception as e:  # a reader's failure is the test's finding, not a crash
        print(f"reading failed: {type(e).__name__}: {e}", file=sys.stderr)
        sys.exit(1)
