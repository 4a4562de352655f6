"""pubsub.toml as the Python bridges read it (hbproto.load_config), against
the committed file."""

import pytest

import hbproto


def test_committed_file_gives_the_documented_defaults():
    cfg = hbproto.load_config(hbproto.repo_root() / "pubsub.toml")
    assert cfg.mode == "peer" and cfg.connect == ["tcp/127.0.0.1:7447"]
    assert cfg.cpu_dma_latency_us is None
    assert cfg.key("step", "pendulum", "a1") == "hetbo/sim/pendulum/a1/step"


def _with_session_line(tmp_path, line):
    text = (hbproto.repo_root() / "pubsub.toml").read_text()
    text = text.replace("connect_retry_max_ms = 1000\n", f"connect_retry_max_ms = 1000\n{line}\n", 1)
    p = tmp_path / "pubsub.toml"
    p.write_text(text)
    return p




def test_cpu_dma_latency_is_read_and_checked(tmp_path):
    assert hbproto.load_config(_with_session_line(tmp_path, "cpu_dma_latency_us = 0")).cpu_dma_latency_us == 0
    for bad in ("cpu_dma_latency_us = -1", "cpu_dma_latency_us = true", 'cpu_dma_latency_us = "0"'):
        with pytest.raises(SystemExit) as e:
            hbproto.load_config(_with_session_line(tmp_path, bad))
        assert "session.cpu_dma_latency_us" in str(e.value)
