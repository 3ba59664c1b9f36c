"""Signing key files."""

import os

import pytest

from quadfo_mav.mavlink.signing import SigningKeyError, load_key

KEY = bytes(range(32))


def _f(tmp_path, name, data, mode=0o600):
    p = tmp_path / name
    p.write_bytes(data)
    os.chmod(p, mode)
    return p


def test_raw_and_hex(tmp_path):
    assert load_key(_f(tmp_path, "raw", KEY)) == KEY
    assert load_key(_f(tmp_path, "hex", KEY.hex().encode() + b"\n")) == KEY
    assert load_key(_f(tmp_path, "HEX", KEY.hex().upper().encode())) == KEY


@pytest.mark.parametrize("mode", [0o640, 0o604, 0o660, 0o644])
def test_group_world_accessible_refused(tmp_path, mode):
    with pytest.raises(SigningKeyError, match="chmod 600") as e:
        load_key(_f(tmp_path, "k", KEY, mode))
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("data", [b"", KEY[:31], KEY + b"x", b"zz" * 32, KEY.hex().encode()[:-1]])
def test_wrong_size_refused(tmp_path, data):
    with pytest.raises(SigningKeyError, match="32 raw bytes or 64 hex"):
        load_key(_f(tmp_path, "k", data))


def test_missing_and_directory(tmp_path):
    with pytest.raises(SigningKeyError, match="does not exist"):
        load_key(tmp_path / "nope")
    with pytest.raises(SigningKeyError, match="not a regular file"):
        load_key(tmp_path)
