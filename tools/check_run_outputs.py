#!/usr/bin/env python3
"""Reads a run's recording and TensorBoard files with the Python tools people use, as an
outside check of what aod writes (run by hand; CI never runs it, the project never needs it).

`pip install mcap jsonschema tensorboard`, then `python3 tools/check_run_outputs.py runs/smoke`
after `aod run --config configs/smoke.json`. Prints, for `eval/episodes.mcap`, the messages
per topic as the `mcap` package reads them and how many fail the JSON schema embedded beside
their channel (by the `jsonschema` package); then, for every stage folder's
`events.out.tfevents.aod`, the scalars per tag as TensorBoard's EventAccumulator reads them.
"""

import glob
import json
import os
import sys

import jsonschema
from mcap.reader import make_reader
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator


def main(run):
    counts, invalid = {}, 0
    with open(os.path.join(run, "eval", "episodes.mcap"), "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            try:
                jsonschema.validate(json.loads(message.data), json.loads(schema.data))
            except jsonschema.ValidationError:
                invalid += 1
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    print(f"episodes.mcap: {sum(counts.values())} messages {counts}, {invalid} invalid")
    for path in sorted(glob.glob(os.path.join(run, "**", "events.out.tfevents.aod"), recursive=True)):
        acc = EventAccumulator(os.path.dirname(path))
        acc.Reload()
        tags = acc.Tags()["scalars"]
        print(os.path.relpath(path, run), {t: len(acc.Scalars(t)) for t in tags})


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "runs/smoke")
