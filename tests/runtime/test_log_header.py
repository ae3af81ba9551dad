"""The run log's header (issue 21, item 12): a CRC-32 over it, so an edited
period or column offset is refused instead of changing the exports; crafted
headers (an object dtype, a config that is a list, an event that is not an
object) are messages; a seeded fuzz of headers finds no traceback."""

from __future__ import annotations

import io
import json
import os
import random
import struct
import zlib

import pytest
from click.testing import CliRunner
from conftest import CONFIGS

from furuta_rt import config
from furuta_rt.cli import main
from furuta_rt.engine import experiment, logs, logstream
from furuta_rt.runtime import exports

FL_FAST = CONFIGS / "paper" / "fl-fast.yaml"


@pytest.fixture(scope="module")
def records():
    cfg = config.load_config(FL_FAST, ["experiment.duration_s=0.5", "experiment.window_s=[0, 0.5]"])
    return cfg, experiment.free_run(cfg).records


def write_log(tmp_path, records, name="run.frlog"):
    cfg, recs = records
    w = logs.LogWriter(tmp_path / name, logs.header(cfg))
    w.records(recs)
    w.event("stop")
    w.close()
    return w.path


def split(path):
    data = path.read_bytes()
    (n,) = struct.unpack("<I", data[7:11])
    return data[:7], json.loads(data[15 : 15 + n]), data[15 + n :]


def rewrite(path, hdr, rest, crc_ok=True, magic=logstream.MAGIC_V2, raw=None):
    body = raw if raw is not None else json.dumps(hdr).encode()
    crc = zlib.crc32(body) if crc_ok else zlib.crc32(body) ^ 1
    if magic == logstream.MAGIC_V1:
        path.write_bytes(magic + struct.pack("<I", len(body)) + body + rest)
    else:
        path.write_bytes(magic + struct.pack("<II", len(body), crc & 0xFFFFFFFF) + body + rest)


def test_an_edited_period_is_refused(tmp_path, records):
    p = write_log(tmp_path, records)
    data = p.read_bytes()
    edited = data.replace(b'"period_s": 0.001', b'"period_s": 0.004', 1)
    assert edited != data
    p.write_bytes(edited)
    with pytest.raises(logs.LogError, match="checksum does not match"):
        logs.read_run(p)
    r = CliRunner().invoke(main, ["log", "dump", str(p)])
    assert r.exit_code == 1 and "checksum does not match" in r.output


def test_an_edited_column_offset_is_refused(tmp_path, records):
    p = write_log(tmp_path, records)
    data = p.read_bytes()
    edited = data.replace(b'"offset": 8,', b'"offset": 9,', 1)
    assert edited != data
    p.write_bytes(edited)
    with pytest.raises(logs.LogError, match="checksum"):
        logs.read_run(p)


@pytest.mark.parametrize(
    "change, fragment",
    [
        (lambda h: h["columns"][0].update(dtype="|O"), "not a plain number"),
        (lambda h: h.update(config=[1, 2]), "config is not an object"),
        (lambda h: h["columns"][1].update(offset=10**6), "outside the"),
        (lambda h: h.update(columns="x"), "columns"),
        (lambda h: h.update(record_size=-1), "record_size"),
        (lambda h: h["columns"].__setitem__(0, 7), "column 0 is not an object"),
    ],
)
def test_crafted_headers_are_messages(tmp_path, records, change, fragment):
    p = write_log(tmp_path, records)
    magic, hdr, rest = split(p)
    change(hdr)
    rewrite(p, hdr, rest)
    with pytest.raises(logs.LogError, match=fragment):
        logs.read_run(p)
    assert "unreadable" in logs.summary_line(p)[1]  # log ls says so, never raises


def test_an_event_that_is_not_an_object_is_a_message(tmp_path, records):
    p = write_log(tmp_path, records)
    payload = b"[1, 2]"
    blk = logs.BLOCK_HDR.pack(logs.BLOCK_MAGIC, logs.KIND_EVENT, len(payload), zlib.crc32(payload))
    with open(p, "ab") as f:
        f.write(blk + payload)
    with pytest.raises(logs.LogError, match="not a JSON object"):
        logs.read_run(p)


def test_a_log_of_before_the_checksum_still_reads(tmp_path, records):
    p = write_log(tmp_path, records)
    magic, hdr, rest = split(p)
    rewrite(p, hdr, rest, magic=logstream.MAGIC_V1)
    run = logs.read_run(p)
    assert not run.header_verified and len(run.records) == len(records[1])
    r = CliRunner().invoke(main, ["log", "dump", str(p), "--out", str(tmp_path / "x.csv")])
    assert r.exit_code == 0 and "before the header checksum" in r.output


def _mutate(rng: random.Random, v, depth=0):
    """A random change somewhere in a JSON value."""
    junk = [None, True, -1, 0, 2**70, 1e308, "x", "|O", "<f8", [], {}, [1, "a"], {"a": 1}]
    if isinstance(v, dict) and v and depth < 4 and rng.random() < 0.7:
        k = rng.choice(list(v))
        v[k] = _mutate(rng, v[k], depth + 1)
        return v
    if isinstance(v, list) and v and depth < 4 and rng.random() < 0.7:
        i = rng.randrange(len(v))
        v[i] = _mutate(rng, v[i], depth + 1)
        return v
    return rng.choice(junk)


def test_fuzzed_headers_give_a_log_error_never_a_traceback(tmp_path, records):
    rng = random.Random(2112)
    p = write_log(tmp_path, records)
    magic, hdr0, rest = split(p)
    body0 = json.dumps(hdr0).encode()
    for i in range(400):
        if i % 4 == 3:  # bytes flipped (the checksum made to match, or not)
            b = bytearray(body0)
            for _ in range(rng.randint(1, 6)):
                b[rng.randrange(len(b))] = rng.randrange(256)
            rewrite(p, None, rest, crc_ok=rng.random() < 0.8, raw=bytes(b))
        else:
            hdr = json.loads(body0)
            for _ in range(rng.randint(1, 3)):
                hdr = _mutate(rng, hdr)
            rewrite(p, hdr, rest)
        try:
            run = logs.read_run(p)
        except logs.LogError:
            logs.summary_line(p)
            continue
        logs.summary_line(p)
        meta = {"source": str(p), "header": run.header, "events": run.events}
        exports.to_csv(run.records, io.StringIO(), meta)


def test_log_ls_lists_a_crafted_log_as_unreadable(tmp_path, records, monkeypatch):
    monkeypatch.setenv("LOGS_DIRECTORY", str(tmp_path))
    p = write_log(tmp_path, records, "run-20260101-000000-fl.frlog")
    magic, hdr, rest = split(p)
    hdr["config"] = "nope"
    rewrite(p, hdr, rest)
    r = CliRunner().invoke(main, ["log", "ls"])
    assert r.exit_code == 0 and "Traceback" not in r.output
    assert os.path.basename(p) in r.output
