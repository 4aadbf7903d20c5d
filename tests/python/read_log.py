"""Read an MCAP log with the standard Python reader both ways a viewer does: seeking (by the
summary, with each chunk's CRC checked) and streaming (record by record, chunk and data CRCs
checked), and print the two message counts as JSON. Exit 1 naming the way that failed.

usage: python3 read_log.py FILE.mcap
"""
import json
import sys

from mcap.reader import NonSeekingReader, SeekingReader


def count(reader_class, path: str) -> int:
    with open(path, "rb") as f:
        return sum(1 for _ in reader_class(f, validate_crcs=True).iter_messages())


def main(path: str) -> int:
    counts = {}
    for name, reader_class in (("seeking", SeekingReader), ("streaming", NonSeekingReader)):
        try:
            counts[name] = count(reader_class, path)
        except Exception as e:  # the test's finding, not a crash
            print(f"{name} read of {path} failed: {type(e).__name__}: {e}", file=sys.stderr)
            return 1
    json.dump(counts, sys.stdout)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
