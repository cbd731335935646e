"""Untrusted policy zips run no code and every network is verified (issue 25).

A pickle payload (``touch <marker>``) in each of the serialised ``data`` entries of every
shipped zip, in each of its ``.pth`` files, as a pickled plain entry and as a new entry:
none may run (its marker must not appear). Entries that the loader rebuilds from the
recorded config load as the clean model; the rest are refused naming file and entry. Also
swapped networks, non-finite weights and the one-line error of every refusal.
"""

from __future__ import annotations

import base64
import io
import json
import re
import shutil
import zipfile
from pathlib import Path

import cloudpickle
import fuzz_policies as fp
import pytest
import torch
from crowdnav_mif.agents.artifact import (
    DIGEST_KEY,
    META_ENTRY,
    PolicyLoadError,
    load_model,
    read_metadata,
)
from crowdnav_mif.agents.safe_load import CHECKED, RESET, config_spaces

POLICIES = Path(__file__).resolve().parents[2] / "agents" / "policies"
SHIPPED = sorted(POLICIES.glob("*.zip"))


def _same_network(model, ref) -> bool:
    a, b = model.policy.state_dict(), ref.policy.state_dict()
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_the_payload_is_live(tmp_path):
    """Unpickled the SB3 way, the payload does run: the markers below mean something."""
    marker = tmp_path / "ran"
    cloudpickle.loads(base64.b64decode(fp.pickle_payload(marker)))
    assert marker.exists()
    marker.unlink()
    with pytest.raises(Exception):  # noqa: B017  (torch refuses before anything runs)
        torch.load(io.BytesIO(fp.torch_payload(marker)), weights_only=True)
    assert not marker.exists()
    torch.load(io.BytesIO(fp.torch_payload(marker)), weights_only=False)
    assert marker.exists()


REFUSED = {"policy.pth", "policy.optimizer.pth", "pytorch_variables.pth", "gamma", "evil"}


def _outcome(target: Path, hostile: bytes, ref, spaces) -> str:
    target.write_bytes(hostile)
    try:
        model, _ = load_model(target, spaces=spaces)
    except PolicyLoadError as exc:
        msg = str(exc)
        assert str(target) in msg and "\n" not in msg, msg
        return "refused"
    return "loaded clean" if _same_network(model, ref) else "CHANGED"


def _setup(shipped: Path, tmp_path: Path):
    spaces = config_spaces(read_metadata(shipped)["config"])  # once: the loads reuse them
    ref, _ = load_model(shipped, spaces=spaces)
    markers = tmp_path / "markers"
    markers.mkdir()
    return spaces, ref, markers, tmp_path / "evil.zip"  # no sidecar: the zip speaks alone


@pytest.mark.parametrize("shipped", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_no_pickle_payload_runs(tmp_path, shipped):
    """Payloads in all serialised entries at once (one load: it loads clean), then one in
    each network file, a plain and a new entry (each refused); no marker appears."""
    spaces, ref, markers, target = _setup(shipped, tmp_path)
    blob = shipped.read_bytes()
    entries = fp.serialised_entries(blob)
    assert len(entries) >= 11 and set(entries) <= set(CHECKED) | set(RESET)
    every = blob
    for key in entries:
        every = fp.with_data_entry(every, key, fp.pickle_payload(markers / f"data.{key}"))
    assert _outcome(target, every, ref, spaces) == "loaded clean"
    outcomes = {entry: _outcome(target, hostile, ref, spaces)
                for what, entry, hostile, _ in fp.hostile_zips(blob, markers)
                if what != "serialised entry"}
    assert outcomes == dict.fromkeys(REFUSED, "refused")
    assert list(markers.iterdir()) == [], "a payload ran"


@pytest.mark.slow
@pytest.mark.parametrize("shipped", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_no_pickle_payload_runs_one_entry_at_a_time(tmp_path, shipped):
    """One payload per zip and entry (N = 12 x 6 + 11 + 7 x 5 = 118 hostile zips)."""
    spaces, ref, markers, target = _setup(shipped, tmp_path)
    blob = shipped.read_bytes()
    outcomes = {}
    for what, entry, hostile, marker in fp.hostile_zips(blob, markers):
        outcomes[entry] = _outcome(target, hostile, ref, spaces)
        assert not marker.exists(), f"payload in {what} '{entry}' ran"
    assert {k for k, v in outcomes.items() if v == "loaded clean"} == set(
        fp.serialised_entries(blob))
    assert {k for k, v in outcomes.items() if v == "refused"} == REFUSED
    assert list(markers.iterdir()) == []


def test_refusals_name_the_file_and_the_entry(tmp_path):
    blob = (POLICIES / "ppo_none-d3.zip").read_bytes()
    target = tmp_path / "evil.zip"
    target.write_bytes(fp.with_data_entry(blob, "evil", fp.pickle_payload(tmp_path / "m"),
                                          new=True))
    with pytest.raises(PolicyLoadError, match=re.escape(
            f"{target}: entry 'evil' of 'data' is a pickle this loader cannot rebuild")):
        load_model(target)
    target.write_bytes(fp.replace_entry(blob, "policy.pth", fp.torch_payload(tmp_path / "m")))
    with pytest.raises(PolicyLoadError, match=re.escape(
            f"cannot read the network 'policy.pth' of policy {target}: UnpicklingError")):
        load_model(target)
    assert not (tmp_path / "m").exists()


def test_trust_pickle_is_the_only_way_past(tmp_path):
    """--trust-pickle loads the SB3 way: then the payload runs (why the flag is dangerous)."""
    blob = (POLICIES / "ppo_none-d3.zip").read_bytes()
    marker = tmp_path / "ran"
    target = tmp_path / "evil.zip"
    target.write_bytes(fp.with_data_entry(blob, "_last_obs", fp.pickle_payload(marker)))
    load_model(target)
    assert not marker.exists()
    load_model(target, trust_pickle=True)
    assert marker.exists()


def test_cli_refuses_a_hostile_zip_in_one_line(tmp_path, capsys):
    from crowdnav_mif.cli import main

    marker = tmp_path / "ran"
    target = tmp_path / "evil.zip"
    blob = (POLICIES / "ppo_none-d3.zip").read_bytes()
    target.write_bytes(fp.with_data_entry(blob, "evil", fp.pickle_payload(marker), new=True))
    assert main(["evaluate", str(target), "--episodes", "1"]) == 1
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and str(target) in err and "'evil'" in err, err
    assert not marker.exists()


def _restamped(tmp_path: Path, src: Path, name: str = "p.zip", **replace: bytes) -> Path:
    target = tmp_path / name
    target.write_bytes(fp.replace_entry(src.read_bytes(), next(iter(replace)),
                                        next(iter(replace.values()))) if replace
                       else src.read_bytes())
    return target


def test_a_swapped_network_is_refused(tmp_path):
    """ppo_cv's policy.pth inside the ppo_mif_wlstm zip (the metadata's digest differs)."""
    with zipfile.ZipFile(POLICIES / "ppo_cv-d3.zip") as zf:
        other = zf.read("policy.pth")
    target = _restamped(tmp_path, POLICIES / "ppo_mif_wlstm-d3.zip", **{"policy.pth": other})
    with pytest.raises(PolicyLoadError, match=re.escape(
            f"policy {target}: 'policy.pth' does not match the digest its metadata records")):
        load_model(target)


def test_a_network_from_before_digests_is_refused_unless_trusted(tmp_path):
    target = tmp_path / "old.zip"
    blob = (POLICIES / "ppo_none-d3.zip").read_bytes()
    with zipfile.ZipFile(io.BytesIO(blob)) as zf:
        meta = json.loads(zf.read(META_ENTRY))
    meta.pop(DIGEST_KEY)
    target.write_bytes(fp.replace_entry(blob, META_ENTRY, json.dumps(meta).encode()))
    with pytest.raises(PolicyLoadError, match="records no digest of 'policy.pth'"):
        load_model(target)
    load_model(target, trust_pickle=True)
    from crowdnav_mif.agents.artifact import restamp

    restamp(target)  # a zip you made: the digest added, the network untouched
    load_model(target)


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), 1e30])
def test_non_finite_or_absurd_weights_are_refused(tmp_path, bad):
    """Even with the digest recomputed to match: refused at load, naming file and tensor."""
    src = POLICIES / "ppo_none-d3.zip"
    with zipfile.ZipFile(src) as zf:
        state = torch.load(io.BytesIO(zf.read("policy.pth")), weights_only=True)
    name = next(k for k in state if k.endswith("weight"))
    state[name] = state[name].clone()
    state[name].view(-1)[0] = bad
    buf = io.BytesIO()
    torch.save(state, buf)
    target = tmp_path / "bad.zip"
    shutil.copy(src, target)
    from crowdnav_mif.agents.artifact import stamp_model

    target.write_bytes(fp.replace_entry(src.read_bytes(), "policy.pth", buf.getvalue()))
    stamp_model(target, {k: v for k, v in read_metadata(src).items() if k != DIGEST_KEY})
    with pytest.raises(PolicyLoadError, match=re.escape(f"policy {target}: ")) as info:
        load_model(target)
    assert name in str(info.value) and "\n" not in str(info.value)


def test_a_zip_whose_metadata_describes_another_model_is_refused(tmp_path):
    """ppo_none's network and data under ppo_mif_wlstm's metadata (digest included)."""
    with zipfile.ZipFile(POLICIES / "ppo_mif_wlstm-d3.zip") as zf:
        meta = zf.read(META_ENTRY)
    blob = fp.replace_entry((POLICIES / "ppo_none-d3.zip").read_bytes(), META_ENTRY, meta)
    target = tmp_path / "p.zip"
    target.write_bytes(blob)
    with pytest.raises(PolicyLoadError, match=re.escape(f"policy {target}: ")):
        load_model(target)


def test_reset_entries_are_the_training_statistics():
    assert set(RESET) == {"_last_obs", "_last_episode_starts", "ep_info_buffer",
                          "ep_success_buffer"}
