"""The wire protocol between tatic's processes, shared by the daemon, robot processes
(`tatic sim`, drivers), recorders and examples.

- `wire`: the binary robot state (`tatic.state/1`) and the JSON command, intent, contact and
  status messages; the JSON Schemas of commands and intent events ship in `schemas/`.
- `net`: Zenoh session config (loopback by default, multicast scouting off, TLS off loopback).

It sits at the bottom layer with `tatic.taxonomy` (DESIGN.md): it imports nothing else from
tatic, so any process that speaks the protocol can use it without the rest of the runtime.
The task message (`tatic.task/1`) is the planner's model and lives in `tatic.planner.task`.
"""

from pathlib import Path

SCHEMAS = Path(__file__).resolve().parent / "schemas"
