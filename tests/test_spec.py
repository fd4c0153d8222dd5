"""The protocol specification (docs/protocol.md) and the golden vectors
(gimbal_jax/hil/golden_vectors.json) are the code's: regenerated here and compared with
the committed files; every vector decodes to its fields and its fields encode to it."""
from __future__ import annotations

import json
import math
import pathlib

import pytest

from gimbal_jax.hil import protocol as pr
from gimbal_jax.hil import spec
from gimbal_jax.hil import timing as T

ROOT = pathlib.Path(__file__).resolve().parents[1]
GOLDEN = json.loads(spec.GOLDEN.read_text(encoding="utf-8"))


def test_committed_spec_is_the_generated_one():
    assert (ROOT / "docs" / "protocol.md").read_text(encoding="utf-8") == spec.render(), \
        "docs/protocol.md is stale: run gimbal-jax hil-spec"


def test_committed_golden_vectors_are_the_generated_ones():
    assert spec.GOLDEN.read_text(encoding="utf-8") == spec.golden_json(), \
        "golden_vectors.json is stale: run gimbal-jax hil-spec"


def _same(a, b):
    if isinstance(a, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return a == b or (a == "NaN" and isinstance(b, float) and math.isnan(b))


@pytest.mark.parametrize("v", GOLDEN["frames"], ids=lambda v: f"{v['message']}-{v['seq']}")
def test_golden_vector_decodes_to_its_fields_and_encodes_to_its_bytes(v):
    data = bytes.fromhex(v["hex"])
    (f,) = pr.FrameDecoder().feed(data)
    assert (f.msg_id, f.seq) == (v["id"], v["seq"])
    assert pr.MESSAGE_NAMES[f.msg_id] == v["message"]
    got = spec.vector_fields(pr.decode_payload(f))
    assert set(got) == set(v["fields"]) and all(_same(v["fields"][k], x) for k, x in got.items())
    assert spec.encode_fields(v["id"], v["seq"], v["fields"]) == data


@pytest.mark.parametrize("v", GOLDEN["rejected"], ids=lambda v: v["counter"])
def test_golden_rejected_frames_yield_nothing_and_are_counted(v):
    d = pr.FrameDecoder()
    assert d.feed(bytes.fromhex(v["hex"])) == [] and d.expire(1e9) == []
    assert getattr(d, v["counter"]) >= 1


def test_golden_file_covers_every_message_both_ways_and_the_edges():
    msgs = {v["message"] for v in GOLDEN["frames"]}
    assert msgs == set(pr.MESSAGE_NAMES.values())
    tel = [v["fields"] for v in GOLDEN["frames"] if v["message"] == "TELEMETRY"]
    assert any(f["n"] == pr.MAX_JOINTS and min(f["counts"]) == -2 ** 31 for f in tel)
    assert any(f["t_us"] == 0xFFFFFFFF for f in tel)
    assert any("NaN" in f["current"] for f in tel)
    assert any(v["seq"] == 0xFFFF for v in GOLDEN["frames"])
    assert sum(v["message"] == "SET_GAINS" for v in GOLDEN["frames"]) >= 3   # in parts


def test_a_nan_setpoint_vector_is_refused_by_the_device(cfg2):
    from gimbal_jax.hil.device import Firmware
    from gimbal_jax.twin.gimbal import KinematicPlant

    fw = Firmware(KinematicPlant(cfg2))
    fw.receive(pr.command(pr.ENABLE, 1))
    (v,) = [v for v in GOLDEN["frames"] if v["message"] == "SET_POINT" and
            "NaN" in v["fields"]["q"]]
    out = fw.receive(bytes.fromhex(v["hex"]))
    assert out == [(pr.nack, (pr.SET_POINT, v["seq"], pr.NACK_NOT_FINITE))]


@pytest.fixture(scope="module")
def cfg2():
    from conftest import CONFIGS
    from gimbal_jax.config import load_config

    return load_config(CONFIGS / "two_axis.yaml")


def test_every_flag_fault_reason_and_timing_constant_is_in_the_spec():
    text = spec.render()
    for k in vars(pr):
        if k.startswith(("FLAG_", "FAULT_", "NACK_")) and isinstance(getattr(pr, k), int):
            assert f"`{k}`" in text, k
    for k in T.CONSTANTS:
        assert f"| `{k}` |" in text, k
    for mode in pr.TEST_MODE_NAMES:
        assert pr.TEST_MODE_NAMES[mode] in text


def test_readme_and_serial_link_point_to_the_spec():
    assert "docs/protocol.md" in (ROOT / "README.md").read_text(encoding="utf-8")
    assert "protocol.md" in (ROOT / "docs" / "serial-link.md").read_text(encoding="utf-8")


def test_golden_file_ships_with_the_package():
    text = (ROOT / "pyproject.toml").read_text(encoding="utf-8")
    assert "hil/golden_vectors.json" in text and "hil/protocol_template.md" in text
