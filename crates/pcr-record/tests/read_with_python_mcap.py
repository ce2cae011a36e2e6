#!/usr/bin/env python3
"""Reads a pcr recording with the PyPI `mcap` package, knowing nothing of our code.

Checks that the file has a summary, that every channel has a JSON Schema, and that
every message is JSON valid against its channel's schema (PyPI `jsonschema`), where
`null` counts as a number: serde_json writes a non-finite float (a failed solve's q)
as null, and the schemas stay plain `number` for the Foxglove app. Prints
{"topic": message_count, ...} as JSON on success; exits 1 with a reason on failure.

usage: read_with_python_mcap.py FILE.mcap
"""

import json
import sys

import jsonschema
from mcap.reader import make_reader


def fail(reason):
    print(f"read_with_python_mcap: {reason}", file=sys.stderr)
    sys.exit(1)


def null_is_a_number(cls):
    """`cls` with `null` accepted wherever the schema says `number`."""
    is_number = cls.TYPE_CHECKER.is_type
    checker = cls.TYPE_CHECKER.redefine(
        "number", lambda checker, value: value is None or is_number(value, "number")
    )
    return jsonschema.validators.extend(cls, type_checker=checker)


def channel_validators(summary):
    """One validator per channel id, from the schemas in the summary section."""
    validators = {}
    for channel in summary.channels.values():
        schema = summary.schemas.get(channel.schema_id)
        if schema is None:
            fail(f"{channel.topic}: no schema")
        if channel.message_encoding != "json" or schema.encoding != "jsonschema":
            fail(f"{channel.topic}: encodings {channel.message_encoding}/{schema.encoding}")
        try:
            document = json.loads(schema.data)
            cls = jsonschema.validators.validator_for(document)
            cls.check_schema(document)
        except (ValueError, jsonschema.SchemaError) as e:
            fail(f"{channel.topic}: schema {schema.name} is not a JSON Schema: {e}")
        validators[channel.id] = null_is_a_number(cls)(document)
    return validators


def main():
    if len(sys.argv) != 2:
        fail("usage: read_with_python_mcap.py FILE.mcap")
    with open(sys.argv[1], "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        if summary is None:
            fail("no summary section")
        validators = channel_validators(summary)
        counts = {channel.topic: 0 for channel in summary.channels.values()}
        for _schema, channel, message in reader.iter_messages():
            try:
                value = json.loads(message.data)
            except ValueError as e:
                fail(f"{channel.topic} seq {message.sequence}: not JSON: {e}")
            error = jsonschema.exceptions.best_match(validators[channel.id].iter_errors(value))
            if error is not None:
                fail(f"{channel.topic} seq {message.sequence}: {error.message}")
            counts[channel.topic] += 1
    print(json.dumps(counts, sort_keys=True))


if __name__ == "__main__":
    main()
