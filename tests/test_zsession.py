"""How every process configures zenoh: no multicast scouting, and no scouting wait at open()."""
from __future__ import annotations

import json

from common.wire.session import make_config


def test_sessions_never_scout_and_do_not_wait_for_scouted_peers():
    for mode in ("router", "peer", "client"):
        config = make_config(mode, listen=["tcp/127.0.0.1:0"])
        assert json.loads(config.get_json("scouting/multicast/enabled")) is False
        # open() of a router otherwise sleeps scouting/delay (500 ms) for peers that cannot exist
        assert json.loads(config.get_json("scouting/delay")) == 0


def test_a_config_file_keeps_its_own_scouting_delay(tmp_path):
    path = tmp_path / "zenoh.json5"
    path.write_text('{ mode: "peer", scouting: { delay: 250, gossip: { enabled: true } } }')
    config = make_config(None, config_file=str(path))
    assert json.loads(config.get_json("scouting/delay")) == 250
    assert json.loads(config.get_json("scouting/multicast/enabled")) is False


def test_a_config_files_mode_is_kept_unless_one_is_asked_for(tmp_path):
    from common.wire.session import config_from_env_and_args
    path = tmp_path / "peer.json5"
    path.write_text('{ mode: "peer" }')
    assert json.loads(config_from_env_and_args(None, None, str(path)).get_json("mode")) == "peer"
    forced = config_from_env_and_args(None, None, str(path), mode="router")
    assert json.loads(forced.get_json("mode")) == "router"
    assert json.loads(config_from_env_and_args(None, None, None).get_json("mode")) == "client"
